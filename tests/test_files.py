"""bt_grasp.files: whole-or-nothing writes, written through links and into devices, never replacing them."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from bt_grasp import files
from bt_grasp.tools.cli import main


def test_a_write_is_whole_or_nothing(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with files.replacing(target) as temporary:
            temporary.write_text("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]  # no temporary left behind
    files.write_text(target, "new")
    assert target.read_text() == "new"


def test_a_link_is_written_through_and_kept(tmp_path: Path) -> None:
    (tmp_path / "real.xml").write_text("old")
    link = tmp_path / "link.xml"
    link.symlink_to("real.xml")
    files.write_text(link, "new")
    assert link.is_symlink() and (tmp_path / "real.xml").read_text() == "new"


@pytest.mark.skipif(os.geteuid() != 0, reason="making a device node needs root")
@pytest.mark.parametrize("command", [
    ["export", "--btcpp", "example", "-o"],
    ["behaviours", "--schema", "-o"],
    ["show", "example", "--svg"],
])
def test_an_output_that_is_a_device_stays_a_device(tmp_path: Path, command: list[str]) -> None:
    null = tmp_path / "null"
    os.mknod(null, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # the same device as /dev/null
    assert main([*command, str(null)]) == 0
    assert stat.S_ISCHR(null.stat().st_mode)
