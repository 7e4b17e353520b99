"""Bad input, cell files and weights: exit 2, no traceback, a message at the file's line.

Cell cases run ``bt-grasp run trees/example.yaml --cell FILE``: every one is refused while the file is read, before
any device is opened (no address is ever connected to).  Weights cases are trees that name a bad weights file,
refused by ``bt-grasp validate`` (and so by ``run``) at the line that names it, before anything is set up.
"""

from __future__ import annotations

import os
import pickle
import re
import zipfile
from pathlib import Path

import pytest

from tests.bad_inputs import Bad, check, ids

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = (REPO / "hal" / "real" / "example_cell.yaml").read_text()
TREE = str(REPO / "trees" / "example.yaml")
C = r"{tmp}/c\.yaml"


def cell(name: str, old: str, new: str, message: str) -> Bad:
    """The example cell file with ``old`` replaced by ``new`` (``old`` must be in it)."""
    assert old in EXAMPLE, old
    return Bad("cell", name, ("run", TREE, "--cell", "{tmp}/c.yaml", "--yes"), message, {"c.yaml": EXAMPLE.replace(old, new, 1)})


def cell_file(name: str, content, message: str, path: str = "{tmp}/c.yaml") -> Bad:
    return Bad("cell", name, ("run", TREE, "--cell", path, "--yes"), message, {"c.yaml": content} if content is not None else {})


def sparse(path: Path) -> None:
    with open(path, "wb") as f:
        f.truncate(2 << 20)


CELLS = [
    cell("lookahead-5", "lookahead_time: 0.1 ", "lookahead_time: 5.0 ", C + r":12:19: arm\.lookahead_time: must be from 0\.03 to 0\.2 s, got 5\.0"),
    cell("lookahead-tiny", "lookahead_time: 0.1 ", "lookahead_time: 0.001 ", C + r":12:19: arm\.lookahead_time: must be from 0\.03 to 0\.2 s"),
    cell("gain-1e9", "gain: 300 ", "gain: 1.0e+9 ", C + r":13:9: arm\.gain: must be from 100 to 2000, got 1000000000\.0"),
    cell("gain-1e9-as-text", "gain: 300 ", "gain: 1e9 ", C + r":13:9: arm\.gain: must be a number, got '1e9' \(YAML reads 1e9 as text"),
    cell("gain-low", "gain: 300 ", "gain: 10 ", C + r":13:9: arm\.gain: must be from 100 to 2000"),
    cell("gain-nan", "gain: 300 ", "gain: .nan ", C + r":13:9: arm\.gain: must be a finite number"),
    cell("mount-nan", "xyz: [0.0, 0.12, -0.03]", "xyz: [.nan, 0.12, -0.03]", C + r":30:10: camera\.mount\.xyz: must be a list of 3 finite numbers"),
    cell("mount-inf-rpy", "rpy: [-0.2443, 0.0, 3.1416]", "rpy: [-0.2443, .inf, 3.1416]", C + r":31:10: camera\.mount\.rpy: must be a list of 3 finite numbers"),
    cell("mount-far", "xyz: [0.0, 0.12, -0.03]", "xyz: [0.0, 1.2, -0.03]", C + r":30:10: camera\.mount\.xyz: the camera must sit within 0\.3 m of the flange"),
    cell("gripper-timeout-zero", "timeout: 1.0                # s per reply", "timeout: 0", C + r":17:12: gripper\.timeout: must be from 0\.01 to 30 s, got 0\.0"),
    cell("gripper-timeout-negative", "timeout: 1.0                # s per reply", "timeout: -1", C + r":17:12: gripper\.timeout: must be from"),
    cell("gripper-timeout-text", "timeout: 1.0                # s per reply", "timeout: soon", C + r":17:12: gripper\.timeout: must be a number"),
    cell("gripper-port-zero", "timeout: 1.0                # s per reply", "timeout: 1.0\n  port: 0", C + r":18:9: gripper\.port: must be from 1 to 65535, got 0"),
    cell("gripper-port-huge", "timeout: 1.0                # s per reply", "timeout: 1.0\n  port: 70000", C + r":18:9: gripper\.port: must be from 1 to 65535"),
    cell("gripper-host-bad", "  # host: 192.168.1.10        # default: the arm's", "  host: 'not a host'", C + r":16:9: gripper\.host: must be a host name or an IP address"),
    cell("gripper-ends-swapped", "open_position: 0 ", "open_position: 255 ", C + r":15:3: gripper: calibration needs 0 <= open < closed <= 255"),
    cell("arm-host-empty", "host: 192.168.1.10          #", "host: ''          #", C + r":8:9: arm\.host: must be a host name or an IP address, got ''"),
    cell("arm-host-spaces", "host: 192.168.1.10          #", "host: 192.168.1.10 and more #", C + r":8:9: arm\.host: must be a host name or an IP address"),
    cell("arm-host-missing", "  host: 192.168.1.10          # the controller's address (Settings > System > Network on the pendant)\n", "",
         C + r":7:3: arm: missing 'host'"),
    cell("arm-host-number", "host: 192.168.1.10          #", "host: 12          #", C + r":8:9: arm\.host: must be a string"),
    cell("arm-backend-unknown", "backend: ur_rtde", "backend: urscript", C + r":7:12: arm\.backend: unknown arm backend 'urscript'"),
    cell("arm-not-mapping", "arm:\n  backend: ur_rtde", "arm: ur5\nold_arm:\n  backend: ur_rtde", C + r":\d+:\d+: "),
    cell("payload-negative", "    mass: 1.15 ", "    mass: -1 ", C + r":10:11: arm\.payload\.mass: must be between 0 and the UR5's 5\.0 kg"),
    cell("payload-cog-far", "cog: [0.0, 0.0, 0.07]", "cog: [0.0, 0.0, 2.0]", C + r":11:10: arm\.payload\.cog: must be within 0\.5 m of the flange"),
    cell("speed-zero", "speed_scaling: 0.25 ", "speed_scaling: 0 ", C + r":32:16: speed_scaling: must be in \(0, 1\]"),
    cell("speed-nan", "speed_scaling: 0.25 ", "speed_scaling: .nan ", C + r":32:16: speed_scaling: must be a finite number"),
    cell("workspace-inverted", "  lo: [-0.2, -0.7, 0.02]", "  lo: [1.2, -0.7, 0.02]", C + r":34:3: workspace: lo .* must be below hi"),
    cell("workspace-huge", "  hi: [0.9, 0.7, 0.8]", "  hi: [10.0, 0.7, 0.8]", C + r":34:3: workspace: must lie within 2 m of the base"),
    cell("home-outside-limits", "home: [3.1416, -1.5708, 1.5708,", "home: [3.1416, -1.5708, 4.0,", C + r":36:7: home: joint 2 at 4\.0 rad is outside the UR5's limits"),
    cell("observe-nan", "observe: [2.8586,", "observe: [.nan,", C + r":37:10: observe: must be a list of 6 finite numbers"),
    cell("observe-five-joints", "observe: [2.8586, -1.8111,", "observe: [", C + r":37:10: observe: must be a list of 6 numbers"),
    cell("no-bins", "  - {class: any, at: [0.4, 0.42, 0.18]}", "  []", C + r":39:\d+: bins: a cell needs at least one bin"),
    cell("bins-missing", "bins:                         #", "old_bins:                     #", C + r":\d+:1: bins: a cell needs at least one bin"),
    cell("two-bins-for-one-class", "  - {class: any, at: [0.4, 0.42, 0.18]}",
         "  - {class: vase, at: [0.4, 0.42, 0.18]}\n  - {class: vase, at: [0.2, 0.42, 0.18]}", C + r":40:5: bins\[1\]: class 'vase' has two bins"),
    cell("bin-3-m-away", "at: [0.4, 0.42, 0.18]", "at: [3.0, 0.42, 0.18]", C + r":39:22: bins\[0\]\.at: the drop point .* 3\.03 m from the base axis"),
    cell("bin-outside-workspace", "at: [0.4, 0.42, 0.18]", "at: [0.4, 0.42, 1.5]", C + r":39:22: bins\[0\]\.at: the drop point .* is outside the workspace"),
    cell("bin-nan", "at: [0.4, 0.42, 0.18]", "at: [0.4, .nan, 0.18]", C + r":39:22: bins\[0\]\.at: must be a list of 3 finite numbers"),
    cell("camera-width-zero", "  width: 640", "  width: 0", C + r":23:10: camera\.width: must be from 1 to 1920, got 0"),
    cell("camera-fps-huge", "  fps: 30", "  fps: 1000", C + r":25:8: camera\.fps: must be from 1 to 90"),
    cell("camera-serial-bad", 'serial: "000000000000"', 'serial: "0000 0000"', C + r":22:11: camera\.serial: must be the camera's serial number"),
    cell("camera-filter-unknown", "    hole_filling: {mode: 1}", "    median: {size: 3}", C + r":21:3: camera: unknown depth filter 'median'"),
    cell("obstacle-negative", "size: [1.5, 1.3, 0.04]", "size: [1.5, -1.3, 0.04]", C + r":41:25: obstacles\[0\]\.size: extents must be positive"),
    cell("unknown-top-key", "speed_scaling: 0.25 ", "speeds: 1\nspeed_scaling: 0.25 ", C + r":32:1: unknown key 'speeds'"),
    cell("duplicate-key", "speed_scaling: 0.25 ", "speed_scaling: 0.3\nspeed_scaling: 0.25 ", C + r":33:1: duplicate key 'speed_scaling'"),
    cell_file("a-list", "- arm\n", C + r":1:1: a cell file is a mapping"),
    cell_file("empty", "", C + r":1:1: a cell file is a mapping"),
    cell_file("nul-byte", EXAMPLE.replace("lab-ur5", "lab\x00ur5").encode(), C + r":5:10: .*U\+0000 \(NUL\)"),
    cell_file("too-large", sparse, C + r":0:0: cell file .* 2,097,152 bytes, more than"),
    cell_file("a-folder", None, r"--cell '{tmp}' is a folder, not a file", path="{tmp}"),
    cell_file("missing", None, r"--cell '{tmp}/none\.yaml' not found", path="{tmp}/none.yaml"),
    cell_file("dev-zero", None, r"--cell '/dev/zero' is not a regular file", path="/dev/zero"),
]


def torch_save(obj):
    def write(path: Path) -> None:
        import torch

        torch.save(obj, path)
    return write


def state(name: str, keep=None):
    def write(path: Path) -> None:
        import torch

        s = torch.load(REPO / "weights" / name, weights_only=True)
        if keep is not None:
            s = keep(s)
        torch.save(s, path)
    return write


class Evil:
    def __reduce__(self):
        return (os.system, ("echo this must never run",))


def evil(path: Path) -> None:
    path.write_bytes(pickle.dumps({"model": Evil()}, protocol=2))


def evil_zip(path: Path) -> None:
    import torch

    torch.save({"model": {"x": Evil()}}, path)


def plain_zip(path: Path) -> None:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("readme.txt", "not weights")


def truncated(path: Path) -> None:
    path.write_bytes((REPO / "weights" / "ggcnn.pt").read_bytes()[:2000])


def ggcnn_tree(weights: str) -> str:
    return f"root:\n  sequence: s\n  children:\n    - behaviour: GenerateGrasps\n      params: {{planner: ggcnn, options: {{weights: {weights}}}}}\n"


def detect_tree(weights: str) -> str:
    return f"root:\n  sequence: s\n  children:\n    - behaviour: Detect\n      params: {{weights: {weights}}}\n"


T = r"{tmp}/t\.yaml"


def weights(name: str, make, message: str, tree=ggcnn_tree, file: str = "w.pt", argv: tuple[str, ...] = (), files: dict | None = None) -> Bad:
    return Bad("weights", name, argv or ("validate", "{tmp}/t.yaml"), message,
               {"t.yaml": tree(file), **({file: make} if make is not None else {}), **(files or {})})


G = T + r":5:51: /s/GenerateGrasps: behaviour 'GenerateGrasps' options 'weights': GG-CNN weights '{tmp}/"
D = T + r":5:25: /s/Detect: behaviour 'Detect' parameter 'weights': detector weights '{tmp}/"

WEIGHTS = [
    weights("missing", None, G + r"w\.pt' not found: train them with 'bt-grasp train ggcnn"),
    weights("a-folder", None, G + r"w\.pt': a folder, not a weights file", files={"w.pt/x": "x"}),
    weights("empty", b"", G + r"w\.pt': expected a PyTorch file written by 'bt-grasp train ggcnn', found an empty file"),
    weights("text", "these are not weights\n", G + r"w\.pt': expected a PyTorch file .*found text \('these are not weights'"),
    weights("random-bytes", bytes(range(1, 256)) * 8, G + r"w\.pt': expected a PyTorch file .*found .*binary data"),
    weights("plain-zip", plain_zip, G + r"w\.pt': expected a PyTorch file .*found a zip archive of 1 file\(s\) without PyTorch's data\.pkl"),
    weights("truncated", truncated, G + r"w\.pt': expected a PyTorch file .*found a damaged zip archive"),
    weights("malicious-pickle", evil, r"\A(?![\s\S]*weights_only=False)[\s\S]*" + G + r"w\.pt': .*found a pickle that holds Python objects .*never loads a weights file unsafely"),
    weights("malicious-torch-file", evil_zip, r"\A(?![\s\S]*weights_only=False)[\s\S]*" + G + r"w\.pt': .*found a pickle that holds Python objects"),
    weights("another-network", state("evaluator.pt"), r"\A(?![\s\S]*Unexpected key)[\s\S]*" + G + r"w\.pt': expected the state of a GG-CNN \(20 tensors.*found that of another network: 20 of its 20 tensors missing"),
    weights("wrong-shapes", state("ggcnn.pt", lambda s: {"model": {k: v[:1] if v.ndim else v for k, v in s["model"].items()}}),
            G + r"w\.pt': expected the state of a GG-CNN .* of another shape"),
    weights("not-a-state", torch_save({"model": [1, 2, 3]}), G + r"w\.pt': expected the GG-CNN's state .*found a list"),
    weights("a-tensor", torch_save([1.0, 2.0]), G + r"w\.pt': expected the GG-CNN's state .*found a list"),
    weights("detector-without-classes", state("detector.pt", lambda s: {"model": s["model"]}), D + r"w\.pt': expected a detector file written by 'bt-grasp train detector' \(model, classes, width\)",
            tree=detect_tree),
    weights("detector-bad-width", state("detector.pt", lambda s: {**s, "width": -3}), D + r"w\.pt': expected a list of class names and a width", tree=detect_tree),
    weights("detector-given-ggcnn", state("ggcnn.pt", lambda s: {**s, "classes": ["a"], "width": 16}), D + r"w\.pt': expected the state of a detector", tree=detect_tree),
    weights("evaluator-text", "x", T + r":5:\d+: /s/EvaluateGrasps: .*grasp evaluator weights '{tmp}/w\.pt': expected a PyTorch file",
            tree=lambda f: f"root:\n  sequence: s\n  children:\n    - behaviour: EvaluateGrasps\n      params: {{weights: {f}}}\n"),
    weights("sampler-text", "x", T + r":5:\d+: /s/GenerateGrasps: .*grasp sampler weights '{tmp}/w\.pt': expected a PyTorch file",
            tree=lambda f: f"root:\n  sequence: s\n  children:\n    - behaviour: GenerateGrasps\n      params: {{planner: learned, options: {{weights: {f}}}}}\n"),
    # a relative path in a tree file is relative to the tree file's folder, not to the working folder
    weights("relative-to-the-tree", None, G + r"weights/ggcnn\.pt' not found", file="weights/ggcnn.pt"),
    # a parameter's value is relative to the file that gives it: here the includer's folder, not the subtree's
    Bad("weights", "relative-to-the-includer", ("validate", "{tmp}/t.yaml"),
        r"{tmp}/sub/look\.yaml:\d+:\d+: /look/Detect: .*detector weights '{tmp}/nets/mine\.pt' not found",
        {"t.yaml": "root:\n  subtree: sub/look.yaml\n  params: {w: nets/mine.pt}\n",
         "sub/look.yaml": "params:\n  w: {}\nroot:\n  behaviour: Detect\n  params: {weights: $w}\n"}),
    Bad("weights", "param-relative-to-the-working-folder", ("run", "{tmp}/t.yaml", "--param", "w=no/such/file.pt"),
        T + r":6:45: /s/Detect: .*detector weights '" + re.escape(str(Path.cwd())) + r"/no/such/file\.pt' not found",
        {"t.yaml": "params:\n  w: {}\nroot:\n  sequence: s\n  children:\n    - {behaviour: Detect, params: {weights: $w}}\n"}),
    weights("run-refuses-before-setup", b"", r"\A(?![\s\S]*setup\(\))[\s\S]*" + G + r"w\.pt': .*found an empty file", argv=("run", "{tmp}/t.yaml")),
]

CASES = CELLS + WEIGHTS


@pytest.mark.parametrize("case", CASES, ids=ids(CASES))
def test_bad_cell_or_weights(case, tmp_path, monkeypatch):
    import hal.real.cell as real

    def never(*args, **kwargs):  # a case must fail validation first: no address is ever connected to
        raise AssertionError("connect_cell was reached")

    monkeypatch.setattr(real, "connect_cell", never)
    check(case, tmp_path)


def test_the_table_is_large_and_every_case_distinct():
    assert len(CELLS) >= 45 and len(WEIGHTS) >= 20
    assert len(set(ids(CASES))) == len(CASES)


def test_the_example_cell_and_the_shipped_weights_pass_their_checks():
    from bt_grasp.weights import check_weights
    from hal.real.cell import load_cell_config

    load_cell_config(REPO / "hal" / "real" / "example_cell.yaml")
    for network, name in (("ggcnn", "ggcnn"), ("detector", "detector"), ("evaluator", "evaluator"), ("sampler", "grasp_vae")):
        assert check_weights(REPO / "weights" / f"{name}.pt", network) == ""
