"""Random scene files and cell files: their loaders give a scene or a cell, or located errors, never anything else.

Documents are the packaged tabletop and the example cell file with values replaced, keys dropped and junk inserted
at random (so most get deep into the checks), random YAML documents, and random bytes.
"""

from __future__ import annotations

from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bt_grasp.yamlsrc import FileErrors
from hal.real.cell import CellConfig, CellFileError, load_cell_config
from hal.sim.scene import SceneError, SceneSpec, load_scene

REPO = Path(__file__).resolve().parents[1]
TABLETOP = yaml.safe_load((REPO / "hal" / "sim" / "scenes" / "tabletop.yaml").read_text())
CELL = yaml.safe_load((REPO / "hal" / "real" / "example_cell.yaml").read_text())

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**12, 10**12), st.floats(-2, 2))
scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=8),
                    st.sampled_from(["auto", "any", "vase", "bin", "removed", "ur_rtde", "1e9", "", "x.stl", "..", "/dev/zero"]))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=8)


def paths(data, prefix=()):
    """Every (path, value) of nested data."""
    yield prefix, data
    if isinstance(data, dict):
        for k, v in data.items():
            yield from paths(v, (*prefix, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from paths(v, (*prefix, i))


@st.composite
def mutated(draw, base):
    """``base`` with a few of its values replaced by random ones, or dropped."""
    import copy

    data = copy.deepcopy(base)
    spots = [p for p, _ in paths(data) if p]
    for _ in range(draw(st.integers(1, 4))):
        path = draw(st.sampled_from(spots))
        parent = data
        try:
            for k in path[:-1]:
                parent = parent[k]
            if draw(st.booleans()) and isinstance(parent, dict):
                parent.pop(path[-1], None)
            else:
                parent[path[-1]] = draw(values)
        except (KeyError, IndexError, TypeError):
            continue
    return data


def dump(data) -> str:
    return yaml.safe_dump(data, allow_unicode=True, sort_keys=False)


def check_scene(tmp_path, content: str | bytes) -> None:
    path = tmp_path / "scene.yaml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8", errors="surrogatepass"))
    try:
        spec = load_scene(path)
    except SceneError as exc:
        assert exc.diagnostics and all(d.file and d.message and d.line >= 0 and d.column >= 0 for d in exc.diagnostics)
    else:
        assert isinstance(spec, SceneSpec)


def check_cell(tmp_path, content: str | bytes) -> None:
    path = tmp_path / "cell.yaml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8", errors="surrogatepass"))
    try:
        config = load_cell_config(path)
    except CellFileError as exc:
        assert exc.diagnostics and all(d.file and d.message and d.line >= 0 and d.column >= 0 for d in exc.diagnostics)
    else:
        assert isinstance(config, CellConfig) and len(config.bins) >= 1


SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@SETTINGS
@given(mutated(TABLETOP))
def test_mutated_scenes_load_or_give_located_errors(tmp_path, data):
    check_scene(tmp_path, dump(data))


@SETTINGS
@given(mutated(CELL))
def test_mutated_cell_files_load_or_give_located_errors(tmp_path, data):
    check_cell(tmp_path, dump(data))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(values.map(dump), st.binary(max_size=200), st.text(max_size=200)))
def test_random_documents_and_bytes_give_located_errors(tmp_path, content):
    check_scene(tmp_path, content)
    check_cell(tmp_path, content)


def test_the_bases_load():
    assert isinstance(load_scene(REPO / "hal" / "sim" / "scenes" / "tabletop.yaml"), SceneSpec)
    assert isinstance(load_cell_config(REPO / "hal" / "real" / "example_cell.yaml"), CellConfig)
    assert issubclass(SceneError, FileErrors) and issubclass(CellFileError, FileErrors)
