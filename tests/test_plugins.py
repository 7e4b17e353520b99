"""Users' behaviours and planners reach the CLI: plugins (``--plugin``, the ``bt_grasp.behaviours`` entry points,
``BT_GRASP_PLUGINS``) in runs, listings and bench workers; ``bt-grasp behaviours --json``; the examples."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from bt_grasp.tools.cli import main
from bt_grasp.tree.registry import PLUGINS_ENV
from conftest import REPO

PLUGIN_ROOT = REPO / "examples" / "plugin"
POLICY_TREE = PLUGIN_ROOT / "trees" / "policy_pick.yaml"
PLUGIN = "bt_grasp_pick_policy"


def cli(*args: str, pythonpath: tuple[Path, ...] = (), timeout: float = 120, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """``bt-grasp ARGS`` in a fresh interpreter with ``pythonpath`` first on its path and no plugins of this environment."""
    env = {k: v for k, v in os.environ.items() if k not in (PLUGINS_ENV, "PYTHONPATH")}
    if pythonpath:
        env["PYTHONPATH"] = os.pathsep.join(str(p) for p in pythonpath)
    return subprocess.run([sys.executable, "-m", "bt_grasp.tools.cli", *args], capture_output=True, text=True, env=env,
                          timeout=timeout, cwd=cwd)


def installed(tmp_path: Path, entry_points: str, name: str = "bt_grasp_pick_policy") -> Path:
    """A folder holding a distribution's metadata with ``entry_points`` (an install without pip: the folder goes on the path)."""
    site = tmp_path / "site"
    info = site / f"{name}-0.1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text(textwrap.dedent(entry_points))
    return site


def plugin_module(tmp_path: Path, name: str, body: str) -> Path:
    """A plugin module ``name`` in ``tmp_path/mods``; the folder."""
    folder = tmp_path / "mods"
    folder.mkdir(exist_ok=True)
    (folder / f"{name}.py").write_text(textwrap.dedent(body))
    return folder


# ------------------------------------------------------------------ bt-grasp run with a plugin's behaviour

def test_run_uses_the_behaviour_of_a_plugin_given_with_plugin():
    allowed = cli("run", "--plugin", PLUGIN, str(POLICY_TREE), "--colour", "never", pythonpath=(PLUGIN_ROOT,))
    assert allowed.returncode == 0, allowed.stderr
    assert "/pick_if_allowed/policy -- 'vase' may be picked" in allowed.stdout
    refused = cli("run", "--plugin", PLUGIN, str(POLICY_TREE), "--set", "target=gear_box", "--quiet", pythonpath=(PLUGIN_ROOT,))
    assert refused.returncode == 1
    assert refused.stdout == ("result: FAILURE [failed] at /pick_if_allowed/policy: 'gear_box' may not be picked (allowed: vase, nozzle) "
                              "(1 tick, t=0.000 s)\n")


def test_an_importable_module_that_is_not_named_is_not_loaded(monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(PLUGIN_ROOT))
    assert main(["run", str(POLICY_TREE)]) == 2
    assert "unknown behaviour 'TargetAllowed'" in capsys.readouterr().err


def test_run_uses_the_behaviour_of_an_installed_entry_point(tmp_path):
    site = installed(tmp_path, """
        [bt_grasp.behaviours]
        pick_policy = bt_grasp_pick_policy:register
    """)
    done = cli("run", str(POLICY_TREE), "--quiet", pythonpath=(site, PLUGIN_ROOT))
    assert done.returncode == 0, done.stderr
    assert done.stdout == "result: SUCCESS (3 ticks, t=0.200 s)\n"
    # named again with --plugin, the installed plugin is loaded once (no clash with itself)
    listed = cli("behaviours", "--plugin", PLUGIN, "--json", pythonpath=(site, PLUGIN_ROOT))
    assert listed.returncode == 0, listed.stderr
    (entry,) = [b for b in json.loads(listed.stdout)["behaviours"] if b["name"] == "TargetAllowed"]
    assert entry["module"] == PLUGIN and entry["plugin"].startswith("pick_policy (entry point 'pick_policy = bt_grasp_pick_policy:register'")
    assert entry["params"] == [{"name": "classes", "type": "list", "required": True, "doc": "the classes that may be picked"}]


def test_a_broken_entry_point_is_exit_2_naming_it(tmp_path):
    site = installed(tmp_path, """
        [bt_grasp.behaviours]
        broken = no_such_package.leaves:register
    """, name="broken_plugin")
    done = cli("validate", str(REPO / "trees" / "example.yaml"), pythonpath=(site,))
    assert done.returncode == 2
    assert done.stderr == ("bt-grasp: plugin broken (entry point 'broken = no_such_package.leaves:register' of broken_plugin, group "
                           "bt_grasp.behaviours): no module named 'no_such_package.leaves' (is it installed, or on PYTHONPATH?)\n")


@pytest.mark.parametrize("name, body, message", [
    ("p_missing", None, "plugin 'p_missing': no module named 'p_missing' (is it installed, or on PYTHONPATH?)"),
    ("p_no_register", "X = 1\n", "plugin 'p_no_register': module 'p_no_register' has no register(registry) function (name one as MODULE:FUNCTION)"),
    ("os:path", None, "plugin 'os:path': 'os:path' is a module ('posixpath'), not a register(registry) function"),
    ("p_dependency", "import surely_not_installed_anywhere\n", "plugin 'p_dependency': module 'p_dependency' imports 'surely_not_installed_anywhere', which is not installed"),
    ("p_raises", "raise RuntimeError('no licence server')\n", "plugin 'p_raises': importing 'p_raises' raised RuntimeError: no licence server"),
    ("p_nothing", "def register(registry):\n    pass\n",
     "plugin 'p_nothing': registered neither a behaviour (registry.register(cls)) nor a grasp planner (bt_grasp.planning.PLANNERS.register(spec))"),
    ("p_clash", """
        from bt_grasp.tree.leaf import Leaf

        class Observe(Leaf):
            '''Not the camera's.'''

        def register(registry):
            registry.register(Observe)
     """, "plugin 'p_clash': behaviour 'Observe' is already registered (by behaviours.cell.Observe); register yours under another name: "
          "registry.register(cls, 'MyName')"),
    ("p_not_a_leaf", "def register(registry):\n    registry.register(dict)\n",
     "plugin 'p_not_a_leaf': only subclasses of bt_grasp.tree.Leaf can be registered, not <class 'dict'>"),
    ("p_planner_clash", """
        from bt_grasp.planning import PLANNERS, PlannerSpec

        def register(registry):
            PLANNERS.register(PlannerSpec("ggcnn", "p_planner_clash:nothing"))
     """, "plugin 'p_planner_clash': planner 'ggcnn' is already registered"),
])
def test_a_plugin_that_cannot_be_loaded_is_exit_2_naming_it(tmp_path, monkeypatch, capsys, name, body, message):
    if body is not None:
        monkeypatch.syspath_prepend(str(plugin_module(tmp_path, name, body)))
    assert main(["show", "--plugin", name, str(REPO / "trees" / "example.yaml")]) == 2
    assert capsys.readouterr().err == f"bt-grasp: {message}\n"
    assert PLUGINS_ENV not in os.environ  # the command's plugins are gone with it


def test_a_plugin_function_is_named_as_module_colon_function(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(plugin_module(tmp_path, "p_named", """
        from py_trees.common import Status
        from bt_grasp.tree.leaf import Leaf

        class Wave(Leaf):
            '''Wave once.'''
            def update(self):
                return Status.SUCCESS

        def add_leaves(registry):
            registry.register(Wave, "WaveOnce")
    """)))
    tree = tmp_path / "wave.yaml"
    tree.write_text("root:\n  behaviour: WaveOnce\n")
    assert main(["run", "--plugin", "p_named:add_leaves", str(tree), "--quiet"]) == 0
    assert main(["run", "--plugin", "p_named:nope", str(tree), "--quiet"]) == 2
    assert main(["run", "--plugin", "p named", str(tree), "--quiet"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == ["bt-grasp: plugin 'p_named:nope': module 'p_named' has no 'nope'",
                   "bt-grasp: plugin 'p named': 'p named' is not MODULE or MODULE:FUNCTION (a dotted Python name)"]


def test_every_command_that_loads_trees_takes_plugin():
    from bt_grasp.tools.cli import build_parser
    from bt_grasp.tools.cli.common import PLUGIN_COMMANDS

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name, parser in sub.choices.items():
        takes = any("--plugin" in a.option_strings for a in parser._actions)
        assert takes == (name in PLUGIN_COMMANDS), name
    assert {"run", "validate", "show", "behaviours", "bench", "scenario"} <= set(sub.choices) & set(PLUGIN_COMMANDS)


def test_a_plugins_planner_is_listed_with_its_plugin(tmp_path):
    mods = plugin_module(tmp_path, "p_planner", """
        from bt_grasp.planning import PLANNERS, PlannerSpec
        from bt_grasp.tree.spec import Param

        def register(registry):
            PLANNERS.register(PlannerSpec("centroid", "p_planner:Centroid", "one top grasp at the cloud's centroid",
                                          params=(Param("width", float, 0.05, "opening, metres", minimum=0.0),), needs=("cloud",)))
    """)
    listed = cli("behaviours", "--plugin", "p_planner", "--json", pythonpath=(mods,))
    assert listed.returncode == 0, listed.stderr
    (planner,) = [p for p in json.loads(listed.stdout)["planners"] if p["name"] == "centroid"]
    assert planner == {"name": "centroid", "doc": "one top grasp at the cloud's centroid", "module": "p_planner", "plugin": "'p_planner'",
                       "params": [{"name": "width", "type": "float", "required": False, "default": 0.05, "doc": "opening, metres",
                                   "minimum": 0.0}],
                       "needs": ["cloud"], "budget": None}
    text = cli("behaviours", "--plugin", "p_planner", pythonpath=(mods,)).stdout
    assert "centroid: one top grasp at the cloud's centroid (needs cloud)" in text


# ------------------------------------------------------------------ workers

def test_a_bench_of_a_plugins_tree_runs_on_two_worker_processes(tmp_path):
    out = tmp_path / "bench"
    done = cli("bench", "--plugin", PLUGIN, "--tree", str(POLICY_TREE), "--scene", "tabletop", "--classes", "vase,gear_box",
               "--trials-per-object", "1", "--workers", "2", "--max-time", "5", "--out", str(out), pythonpath=(PLUGIN_ROOT,), timeout=300)
    assert done.returncode == 0, done.stderr
    records = {r["object"]: r for r in map(json.loads, (out / "results.jsonl").read_text().splitlines())}
    # each worker loaded the plugin: the policy let the vase through (the stand-in pick then succeeded, the judge saw no pick) and refused the gear box
    assert records["vase"]["error"] == "none" and records["vase"]["ticks"] == 3
    assert records["gear_box"]["node"] == "/pick_if_allowed/policy" and records["gear_box"]["message"].startswith("'gear_box' may not be picked")


def test_a_worker_with_neither_the_environment_nor_the_path_gets_the_plugins_from_its_initializer(tmp_path, monkeypatch):
    """What a Ray task runs (``run_bundled``) on a worker started without the driver's environment: the executor's
    initializer names the plugins and the folder they were imported from."""
    import argparse

    from bt_grasp.tools.cli.common import executor, start_worker

    monkeypatch.syspath_prepend(str(PLUGIN_ROOT))
    monkeypatch.setenv(PLUGINS_ENV, PLUGIN)
    from behaviours import default_registry

    assert "TargetAllowed" in default_registry()  # (imports the plugin, as the driver's check of the trees does)
    made = executor(argparse.Namespace(workers=1, ray=None, time_limit=60.0, retries=0))
    made.close()
    assert made.initializer is start_worker and made.initargs == (PLUGIN, (str(PLUGIN_ROOT),), None, ())
    script = ("import sys; from bt_grasp.tools.executor import run_bundled; from bt_grasp.tools.cli.common import start_worker;"
              "from behaviours import default_registry;"
              f"print(run_bundled(lambda _: 'TargetAllowed' in default_registry(), None, None, start_worker, {made.initargs!r}))")
    env = {k: v for k, v in os.environ.items() if k not in (PLUGINS_ENV, "PYTHONPATH")}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120, cwd=tmp_path)
    assert done.stdout == "True\n", done.stderr


# ------------------------------------------------------------------ bt-grasp behaviours --json

def test_behaviours_json_lists_each_behaviour_and_planner(capsys):
    assert main(["behaviours", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    by_name = {b["name"]: b for b in data["behaviours"]}
    observe = by_name["Observe"]
    assert (observe["module"], observe["class"], observe["plugin"]) == ("behaviours.cell", "Observe", None)
    assert observe["params"] == [{"name": "min_valid", "type": "float", "required": False, "default": 0.05,
                                  "doc": "least fraction of valid depth pixels for a usable frame", "minimum": 0.0, "maximum": 1.0},
                                 {"name": "mask_held", "type": "bool", "required": False, "default": False,
                                  "doc": "leave the object in the hand (held_object) and the fingers out of the frame's depth "
                                         "(false: the frame as the camera gave it)"}]
    assert observe["writes"] == [{"name": "frame", "key": "frame", "doc": "the RGB-D frame (colour, depth in metres, intrinsics, T_base_cam)"}]
    planner = by_name["GenerateGrasps"]["params"][0]
    assert planner["name"] == "planner" and planner["required"] and "default" not in planner
    assert {"name": "mask", "key": "target_mask", "doc": "(H, W) bool pixels of the requested object", "optional": True} in by_name["GenerateGrasps"]["reads"]
    planners = {p["name"]: p for p in data["planners"]}
    assert {"ggcnn", "geometric", "learned", "oracle"} <= set(planners)
    assert planners["oracle"]["module"] == "hal.sim.oracle" and planners["ggcnn"]["budget"] == "top_k"
    assert {"name": "weights", "type": "str", "required": False, "default": "weights/ggcnn.pt",
            "doc": "GG-CNN weights file (from 'bt-grasp train ggcnn')", "weights": "ggcnn"} in planners["ggcnn"]["params"]


def test_behaviours_out_needs_json_or_schema(capsys, tmp_path):
    assert main(["behaviours", "--out", str(tmp_path / "x.json")]) == 2
    assert main(["behaviours", "--json", "--schema"]) == 2
    assert main(["behaviours", "--json", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--out writes the JSON of --json or --schema: give one of them" in err and "is a folder, not a file" in err
    assert not (tmp_path / "x.json").exists()


# ------------------------------------------------------------------ the examples

def test_the_custom_leaf_example_runs_against_the_simulated_cell(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != PLUGINS_ENV}
    done = subprocess.run([sys.executable, str(REPO / "examples" / "custom_leaf.py"), "--seed", "3"], capture_output=True, text=True,
                          env=env, timeout=180, cwd=tmp_path)  # from another folder: the example finds its tree beside itself
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("result: SUCCESS after ")
    distance = float(lines[1].removeprefix("nearest surface: ").removesuffix(" m from the camera"))
    assert 0.2 < distance < 1.0  # the camera at the observation pose looks down on the table from about half a metre
