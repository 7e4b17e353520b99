"""The user files a simulated cell reads, so that a remote worker can be sent them and build the same cell."""

from __future__ import annotations

from pathlib import Path

from hal.sim.scene import PACKAGED, load_scene


def input_files(scene: str, objects: str) -> list[Path]:
    """The user files of a scene and an object set name (a scene file and its meshes; a mesh directory); packaged ones need none."""
    files: list[Path] = []
    if scene not in PACKAGED:
        files += [Path(scene)] + [Path(f.mesh) for f in load_scene(scene).furniture if f.mesh]
    if Path(objects).is_dir():
        files.append(Path(objects))
    return files
