"""Tree pictures: the tidy layout (no two boxes overlap, parents above and centred over their children), the SVG
(well-formed XML whatever the names, an id from each path, hover titles with parameters and ports), the PNG, and
``bt-grasp show --svg/--png``."""

from __future__ import annotations

import io
import itertools
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from PIL import Image

from bad_inputs import run_cli
from bt_grasp.tree.loader import NodeInfo, load_tree
from bt_grasp.tree.picture import caption, layout_tree, node_id, to_png, to_svg
from bt_grasp.tree.text import printable
from conftest import REPO

SVG = "{http://www.w3.org/2000/svg}"


def node(path: str, kind: str = "behaviour", type_: str | None = None, **attrs: object) -> NodeInfo:
    return NodeInfo(path, path.rsplit("/", 1)[1], kind, type_ or kind, path.count("/") - 1, "", 0, dict(attrs))


def chain_and_fan() -> list[NodeInfo]:
    """A tree with a deep chain beside wide fans, so that subtrees must be pushed apart level by level."""
    nodes = [node("/r", "sequence")]
    for i in range(3):
        nodes.append(node(f"/r/s{i}", "selector"))
        nodes += [node(f"/r/s{i}/leaf_with_a_long_name_{j}", type_="SucceedAfter") for j in range(4 - i)]
    nodes.append(node("/r/deep", "retry", attempts=3))
    path = "/r/deep"
    for d in range(6):
        path += f"/d{d}"
        nodes.append(node(path, "inverter" if d < 5 else "behaviour"))
    nodes.append(node("/r/last", type_="Wait"))
    return nodes


def check_tidy(nodes: list[NodeInfo]) -> None:
    layout = layout_tree(nodes)
    boxes = layout.boxes
    assert [b.node.path for b in boxes] == [n.path for n in nodes]
    for a, b in itertools.combinations(boxes, 2):
        apart = a.x + a.width <= b.x or b.x + b.width <= a.x or a.y + a.height <= b.y or b.y + b.height <= a.y
        assert apart, f"{a.node.path} and {b.node.path} overlap"
    for parent, child in layout.edges:
        assert boxes[parent].y + boxes[parent].height < boxes[child].y, (boxes[parent].node.path, boxes[child].node.path)
        assert boxes[child].node.depth == boxes[parent].node.depth + 1
    for i in {p for p, _ in layout.edges}:
        kids = [boxes[c] for p, c in layout.edges if p == i]
        assert boxes[i].centre_x == pytest.approx((kids[0].centre_x + kids[-1].centre_x) / 2)
        assert [k.x for k in kids] == sorted(k.x for k in kids)  # children left to right in their order
    assert len(layout.edges) == len(nodes) - 1
    assert all(0 < b.x and b.x + b.width < layout.width and 0 < b.y and b.y + b.height < layout.height for b in boxes)


def test_layout_of_the_shipped_pick_has_no_overlap_and_parents_above(registry):
    check_tidy(load_tree(REPO / "trees" / "pick_tabletop.yaml", registry).nodes)


def test_layout_of_a_deep_chain_beside_wide_fans_is_tidy():
    nodes = chain_and_fan()
    check_tidy(nodes)
    layout = layout_tree(nodes)
    # compact: the deep chain tucks under its neighbours' levels instead of starting right of every leaf
    widest_level = max(sum(b.width for b in layout.boxes if b.node.depth == d) for d in range(8))
    assert layout.width < widest_level + 20 * 12 + 2 * 16


def test_a_single_node_and_no_nodes():
    layout = layout_tree([node("/only")])
    assert len(layout.boxes) == 1 and layout.edges == ()
    with pytest.raises(ValueError, match="at least one node"):
        layout_tree([])


def test_svg_is_well_formed_with_an_id_and_a_title_per_node(registry):
    tree = load_tree(REPO / "trees" / "pick_tabletop.yaml", registry)
    root = ET.fromstring(to_svg(layout_tree(tree.nodes), title="pick"))
    groups = root.findall(f".//{SVG}g[@data-path]")
    assert [g.get("data-path") for g in groups] == [n.path for n in tree.nodes]
    assert [g.get("id") for g in groups] == [node_id(n.path) for n in tree.nodes]
    detect = next(g for g in groups if g.get("data-path").endswith("find_target/look/Detect"))
    title = detect.find(f"{SVG}title").text
    assert "min_score = 0.5" in title and "reads: /frame, /target" in title and "writes: /target_mask, /detections" in title
    classes = {g.get("data-path").rsplit("/", 1)[1]: g.get("class").split() for g in groups}
    assert "composite" in classes["pick"] and "decorator" in classes["attempts"] and "subtree" in classes["take"] \
        and "behaviour" in classes["Detect"]
    texts = {g.get("data-path").rsplit("/", 1)[1]: [t.text for t in g.findall(f"{SVG}text")] for g in groups}
    assert texts["pick"] == ["→ pick", "sequence"] and texts["window"][0] == "? window" and texts["transport"][0] == "⇉ transport"
    assert texts["attempts"] == ["attempts", "retry ×3"] and texts["take"][1] == "subtree grasp_and_bin.yaml"


HOSTILE = ['</text></g><script>alert(1)</script>', 'a"b\'c&d<e>f', "line\nbreak\x1b[31m\x01", "]]><!--", "ünï ⇉ cödé"]


def test_svg_escapes_hostile_names_parameters_and_ports():
    nodes = [node("/root", "sequence")] + [
        NodeInfo(f"/root/{name}", name, "behaviour", f"T{name}", 1, "", 0, {name: name}, (f"/{name}",), ()) for name in HOSTILE]
    text = to_svg(layout_tree(nodes, feedback_line=True), title=HOSTILE[0])
    root = ET.fromstring(text)  # well-formed: nothing closed early, no character XML cannot hold
    assert "<script" not in text and root.find(f".//{SVG}script") is None
    groups = root.findall(f".//{SVG}g[@data-path]")
    assert [g.get("data-path") for g in groups][1:] == [printable(f"/root/{name}") for name in HOSTILE]
    assert [g.get("data-index") for g in groups] == [str(i) for i in range(len(nodes))]
    assert len({g.get("id") for g in groups}) == len(groups)
    for g, name in zip(groups[1:], HOSTILE):
        shown = g.find(f"{SVG}text").text
        assert shown == printable(name) or (shown.endswith("…") and printable(name).startswith(shown[:-1]))
        assert f"{printable(name)} = {printable(name)}" in g.find(f"{SVG}title").text
        assert "\n" not in shown and "\x1b" not in shown


def test_node_ids_are_one_to_one_and_xml_names():
    paths = ["/a/b", "/a.b", "/a-2f-b", "/a_b", "/a b", "/a/b/", "/ä", "/-e4-"]
    ids = [node_id(p) for p in paths]
    assert len(set(ids)) == len(ids)
    assert all(i[0].isalpha() and all(c.isascii() and (c.isalnum() or c in "._-") for c in i) for i in ids)


def test_captions_say_the_main_attribute():
    assert caption(node("/r/t", "timeout", seconds=2.5)) == "timeout 2.5 s"
    assert caption(node("/r/g", "guard", key="/settled", op="==", value=True)) == "guard /settled == true"
    assert caption(node("/r/p", "parallel", policy="one")) == "parallel (one)"
    assert caption(node("/r/x", "behaviour", "Detect")) == "Detect"


def test_png_is_drawn_at_the_layouts_size():
    layout = layout_tree(chain_and_fan())
    data = to_png(layout, scale=1.5)
    image = Image.open(io.BytesIO(data))
    assert image.format == "PNG" and image.size == (round(layout.width * 1.5), round(layout.height * 1.5))
    assert len(set(image.convert("L").getcolors(maxcolors=256) or range(256))) > 10  # boxes and text, not a blank page


def test_show_writes_svg_and_png(tmp_path: Path):
    svg, png = tmp_path / "pics" / "tree.svg", tmp_path / "tree.png"
    code, out, err = run_cli(["show", str(REPO / "trees" / "example.yaml"), "--svg", str(svg), "--png", str(png)])
    assert code == 0 and out == "" and err == ""
    assert ET.parse(svg).getroot().tag == f"{SVG}svg"
    assert Image.open(png).format == "PNG"
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["pics", "tree.png", "tree.svg"]  # no temporary left


@pytest.mark.parametrize("argv, message", [
    (["--svg", "{tmp}/a_file/x.svg"], "is a file, so no file can be made under it"),
    (["--png", "{tmp}"], "is a folder, not a file"),
    (["--svg", "{tree}"], "one of the command's input files"),
    (["--dot", "--svg", "{tmp}/x.svg"], "--dot prints the tree; --svg draws it into a file: give one"),
])
def test_show_refuses_a_bad_output_with_exit_2(tmp_path: Path, argv: list[str], message: str):
    tree = tmp_path / "tree.yaml"
    tree.write_text((REPO / "trees" / "example.yaml").read_text().replace("subtrees/", f"{REPO}/trees/subtrees/"))
    (tmp_path / "a_file").write_text("x")
    argv = [a.format(tmp=tmp_path, tree=tree) for a in argv]
    code, out, err = run_cli(["show", str(tree), *argv])
    assert code == 2 and message in err and err.count("\n") == 1 and out == ""
    assert tree.read_text().startswith("#")  # the input was not overwritten
