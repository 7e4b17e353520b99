"""The package works from anywhere: the built wheel, installed (not editable) in a fresh venv, runs the quick start from an
empty folder outside the checkout; in the checkout the shipped trees and weights are the repository's own folders."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import bt_grasp
from bt_grasp.shipped import TREES, WEIGHTS, shipped_tree, tree_names
from bt_grasp.tools.cli import main

CHECKOUT = Path(__file__).resolve().parents[1]
#: What a wheel is built from: the project's metadata and its packages, with the folders bt_grasp/shipped links to.
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "bt_grasp", "behaviours", "hal", "trees", "weights")


def _version() -> str:
    """pyproject.toml's version (the one source of the installed distribution's)."""
    return re.search(r'^version = "([^"]+)"', (CHECKOUT / "pyproject.toml").read_text(), re.MULTILINE).group(1)


def test_in_the_checkout_the_shipped_trees_and_weights_are_the_repositorys_folders():
    assert (TREES / "pick_tabletop.yaml").resolve() == CHECKOUT / "trees" / "pick_tabletop.yaml"
    assert (WEIGHTS / "detector.pt").resolve() == CHECKOUT / "weights" / "detector.pt"
    assert {"pick_tabletop", "example", "subtrees/release", "ablation/printer_stages_1_6"} <= set(tree_names())
    assert shipped_tree("pick_tabletop") == shipped_tree("pick_tabletop.yaml") == shipped_tree("trees/pick_tabletop.yaml") \
        == TREES / "pick_tabletop.yaml"
    assert shipped_tree("../pyproject") is None and shipped_tree("nope") is None
    assert bt_grasp.__version__ == _version()


def test_a_shipped_tree_is_found_by_name_and_a_file_of_that_name_wins(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["validate", "pick_tabletop", "subtrees/release"]) == 0
    assert main(["run", "pick_tabletp"]) == 2
    err = capsys.readouterr().err
    assert "pick_tabletp:0:0: cannot read tree file 'pick_tabletp': no such file, and no shipped tree of that name (did you mean " \
           "'pick_tabletop'?) (shipped trees: " in err and " example, " in err and "ablation/..., subtrees/...)" in err
    (tmp_path / "pick_tabletop").write_text("name: mine\nroot: {behaviour: Fail}\n")
    assert main(["run", "pick_tabletop", "--quiet"]) == 1  # the file in the working folder, not the shipped pick
    assert capsys.readouterr().out.startswith("result: FAILURE")
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"bt-grasp {_version()}"


def _build_wheel(tmp_path: Path) -> Path:
    """The wheel built from a copy of the checkout's sources (nothing written into the checkout, nothing downloaded)."""
    source = tmp_path / "source"
    source.mkdir()
    for name in SOURCES:
        path = CHECKOUT / name
        if path.is_dir():
            shutil.copytree(path, source / name, symlinks=True, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(path, source / name)
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "--no-index", "-w", str(dist),
                    str(source)], check=True, timeout=300)
    (wheel,) = dist.glob("bt_grasp-*.whl")
    return wheel


def test_the_wheel_installed_in_a_fresh_venv_runs_the_quick_start_from_an_empty_folder(tmp_path):
    wheel = _build_wheel(tmp_path)
    names = set(zipfile.ZipFile(wheel).namelist())
    for shipped in ("bt_grasp/shipped/trees/pick_tabletop.yaml", "bt_grasp/shipped/trees/subtrees/grasp_and_bin.yaml",
                    "bt_grasp/shipped/trees/ablation/printer_stages_1_6.yaml", "bt_grasp/shipped/weights/detector.pt",
                    "bt_grasp/shipped/weights/detector.pt.md", "bt_grasp/shipped/weights/ggcnn.json", "hal/sim/scenes/tabletop.yaml",
                    f"bt_grasp-{_version()}.dist-info/licenses/LICENSE"):
        assert shipped in names, shipped

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet", "--no-deps", "--no-index", str(wheel)],
                   check=True, timeout=300)
    # the dependencies from this environment's site-packages, as plain path entries: its .pth files (the editable
    # install's finder, which maps bt_grasp to the checkout) are not run from there
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], capture_output=True,
                               text=True, check=True).stdout.strip())
    ours = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (site / "dependencies_of_the_dev_venv.pth").write_text("".join(f"{p}\n" for p in ours))

    empty = tmp_path / "empty"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "BT_GRASP_PLUGINS", "VIRTUAL_ENV")}
    where = subprocess.run([str(python), "-c", "import bt_grasp, behaviours, hal, bt_grasp.shipped as s; "
                            "print(bt_grasp.__file__, behaviours.__file__, hal.__file__, s.TREES, sep='\\n')"],
                           cwd=empty, env=env, capture_output=True, text=True, check=True, timeout=120).stdout.split()
    assert len(where) == 4 and all(Path(p).is_relative_to(site) for p in where), where  # the wheel's, not the checkout's

    command = venv / "bin" / "bt-grasp"
    version = subprocess.run([str(command), "--version"], cwd=empty, env=env, capture_output=True, text=True, timeout=120)
    assert (version.returncode, version.stdout.strip()) == (0, f"bt-grasp {_version()}")
    run = subprocess.run([str(command), "run", "pick_tabletop", "--target", "vase"], cwd=empty, env=env, capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert run.stdout.splitlines()[-1].startswith("result: SUCCESS")
    assert [p.relative_to(empty).parent.as_posix() for p in empty.rglob("*.png")][:1] == ["out/runs/pick_tabletop-1"]  # its pictures, here
