"""The trees and weights that ship with bt-grasp, found wherever it is installed.

:data:`ROOT` holds ``trees/`` (with ``subtrees/`` and ``ablation/``) and
``weights/`` (the networks, their ``.json`` settings and model cards).  In a
checkout, ``bt_grasp/shipped/trees`` and ``bt_grasp/shipped/weights`` are
links to the repository's own ``trees/`` and ``weights/`` folders, so that
the paths the documentation uses (``trees/pick_tabletop.yaml``) and the
shipped ones are the same files; a wheel holds copies of them as package
data.  A behaviour's default weights path (``weights/ggcnn.pt``) is relative
to :data:`ROOT`, and a command that takes a tree finds a shipped one by its
name (:func:`shipped_tree`: ``bt-grasp run pick_tabletop``).
"""

from __future__ import annotations

from pathlib import Path

#: The folder that holds the shipped ``trees/`` and ``weights/``.
ROOT = Path(__file__).resolve().parent
#: The shipped trees (``pick_tabletop.yaml``, ``subtrees/release.yaml``, ``ablation/...``).
TREES = ROOT / "trees"
#: The shipped weights (``detector.pt`` and the others, each with its model card).
WEIGHTS = ROOT / "weights"
#: The suffix of a tree file, left off in a shipped tree's name.
TREE_SUFFIX = ".yaml"


def tree_names() -> list[str]:
    """The names of the shipped trees: their paths under :data:`TREES` without ``.yaml``, sorted
    (``example``, ``pick_tabletop``, ``subtrees/release``)."""
    return sorted(p.relative_to(TREES).with_suffix("").as_posix() for p in TREES.rglob(f"*{TREE_SUFFIX}") if p.is_file())


def shipped_tree(name: str) -> Path | None:
    """The shipped tree file of ``name`` (``pick_tabletop``, ``pick_tabletop.yaml`` or ``trees/pick_tabletop.yaml``,
    ``subtrees/release``); None when no shipped tree has that name."""
    name = name.strip().replace("\\", "/")
    if name.startswith("trees/"):
        name = name[len("trees/"):]
    if name.endswith(TREE_SUFFIX):
        name = name[: -len(TREE_SUFFIX)]
    return TREES / f"{name}{TREE_SUFFIX}" if name in tree_names() else None
