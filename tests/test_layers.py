"""The layers import only downwards (docs: DESIGN.md, "Layout"), checked on every module's imports, at module and function level.

1 engine (``bt_grasp`` but its ``tools``) imports neither ``hal``, ``behaviours`` nor ``bt_grasp.tools``;
2 devices (``hal``) import nothing of the tree engine (``bt_grasp.tree``), of ``behaviours`` or of ``bt_grasp.tools``;
3 leaves (``behaviours``) import nothing of ``bt_grasp.tools``;
4 tools: ``bench`` and ``datasets`` do not import each other.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: (layer, its files, the modules it must not import, why)
RULES = [
    ("engine", lambda rel: rel.parts[0] == "bt_grasp" and rel.parts[1:2] != ("tools",), ("hal", "behaviours", "bt_grasp.tools"),
     "the engine uses neither the devices, the leaves nor the tools"),
    ("hal", lambda rel: rel.parts[0] == "hal", ("bt_grasp.tree", "behaviours", "bt_grasp.tools"),
     "the HAL uses nothing of the tree engine, the leaves or the tools"),
    ("behaviours", lambda rel: rel.parts[0] == "behaviours", ("bt_grasp.tools",), "the leaves use nothing of the tools"),
    ("bench", lambda rel: rel.parts[:3] == ("bt_grasp", "tools", "bench"), ("bt_grasp.tools.datasets",),
     "bench and datasets share what they need through hal.sim or a tools module, not each other"),
    ("datasets", lambda rel: rel.parts[:3] == ("bt_grasp", "tools", "datasets"), ("bt_grasp.tools.bench",),
     "bench and datasets share what they need through hal.sim or a tools module, not each other"),
]


def module_name(rel: Path) -> str:
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported(path: Path, root: Path = REPO) -> list[tuple[int, str]]:
    """Every module an import statement of the file names (``from a import b`` names ``a`` and ``a.b``), with its line."""
    rel = path.relative_to(root)
    package = module_name(rel).split(".") if rel.name == "__init__.py" else module_name(rel).split(".")[:-1]
    out: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the file's package
                anchor = package[: len(package) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            out.append((node.lineno, base))
            out += [(node.lineno, f"{base}.{alias.name}") for alias in node.names if alias.name != "*"]
    return out


def sources() -> list[Path]:
    return sorted(p for top in ("bt_grasp", "hal", "behaviours") for p in (REPO / top).rglob("*.py") if "__pycache__" not in p.parts)


def within(name: str, forbidden: str) -> bool:
    return name == forbidden or name.startswith(forbidden + ".")


def test_the_checked_modules_are_found():
    rels = [p.relative_to(REPO) for p in sources()]
    for layer, member, _, _ in RULES:
        assert any(member(r) for r in rels), f"no module of layer '{layer}' found: the rule checks nothing"


@pytest.mark.parametrize("layer", [r[0] for r in RULES])
def test_imports_go_down_the_layers_only(layer):
    _, member, forbidden, why = next(r for r in RULES if r[0] == layer)
    offences = []
    for path in sources():
        rel = path.relative_to(REPO)
        if not member(rel):
            continue
        for line, name in imported(path):
            bad = next((f for f in forbidden if within(name, f)), None)
            if bad is not None:
                offences.append(f"{rel}:{line}: imports {name} ({layer} must not import {bad})")
    assert not offences, f"{why}:\n" + "\n".join(dict.fromkeys(offences))


def test_the_checker_sees_function_level_and_relative_imports(tmp_path):
    """The parser finds an import inside a function, and resolves ``from ..x import y`` against the file's package."""
    fake = tmp_path / "bt_grasp" / "perception"
    fake.mkdir(parents=True)
    (fake / "thing.py").write_text("def f():\n    from hal.sim import cell\n\nfrom ..tools import perf\n")
    names = imported(fake / "thing.py", tmp_path)
    assert (2, "hal.sim.cell") in names and (4, "bt_grasp.tools.perf") in names


def test_importing_the_hal_loads_nothing_of_the_tree_engine():
    """Not only the HAL's own imports: nothing they import in turn pulls in bt_grasp.tree or py_trees."""
    import subprocess
    import sys

    code = ("import sys, hal.interfaces, hal.faults, hal.real.cell, hal.sim.cell, hal.sim.oracle, hal.sim.decompose, hal.emulated.ur_host;"
            "bad = sorted(m for m in sys.modules if m.startswith(('bt_grasp.tree', 'py_trees', 'behaviours', 'bt_grasp.tools')));"
            "print(bad); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
