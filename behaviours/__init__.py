"""py_trees leaves of bt-grasp: thin, they read the blackboard, hand the work to a planner of the engine, poll, write back.

:func:`default_registry` gives a registry with every behaviour this package
ships; a user adds their own with ``registry.register(MyLeaf)``.
"""

from pathlib import Path

from bt_grasp.tree.registry import Registry, load_plugins


def default_registry() -> Registry:
    """A new registry holding every behaviour that ships with bt-grasp, and those of the plugins: the installed entry points
    of the ``bt_grasp.behaviours`` group and the modules ``BT_GRASP_PLUGINS`` names (:mod:`bt_grasp.tree.registry`).

    The modules of cell behaviours import the HAL's interfaces (not pybullet);
    they are imported here, when a registry is made.

    Raises:
        bt_grasp.tree.registry.PluginError: a plugin that cannot be loaded.
    """
    import behaviours.oracle  # noqa: F401  (registers the simulator's oracle planner by name)
    from behaviours.cell import CELL_BEHAVIOURS
    from behaviours.clutter import CLUTTER_BEHAVIOURS
    from behaviours.generate import GenerateGrasps
    from behaviours.planar import PLANAR_BEHAVIOURS
    from behaviours.scripted import SCRIPTED
    from behaviours.sixdof import SIXDOF_BEHAVIOURS
    from behaviours.uncover import UNCOVER_BEHAVIOURS

    return load_plugins(Registry((*SCRIPTED, *CELL_BEHAVIOURS, GenerateGrasps, *PLANAR_BEHAVIOURS, *SIXDOF_BEHAVIOURS, *CLUTTER_BEHAVIOURS,
                                 *UNCOVER_BEHAVIOURS), scene_check=check_scene))


def check_scene(value: str, folder: Path) -> tuple[str, list[str]]:
    """A tree file's ``scene:``: a packaged scene, or a scene file relative to the tree file's folder, loaded and checked
    (:func:`hal.sim.scene.load_scene`); the scene to run and the problems found."""
    from hal.sim.scene import PACKAGED, SceneError, load_scene

    if value in PACKAGED:
        return value, []
    path = (folder / value).resolve()
    looks_like_file = "/" in value or value.endswith((".yaml", ".yml"))
    if not looks_like_file and not path.exists():
        from bt_grasp.tree.registry import suggest

        return value, [f"unknown scene '{value}'{suggest(value, PACKAGED)}: a packaged scene ({', '.join(PACKAGED)}) or a scene file "
                       "(its path relative to this tree file)"]
    try:
        load_scene(path)
    except SceneError as exc:
        return str(path), [f"scene file '{value}': {d}" for d in exc.diagnostics]
    return str(path), []


__all__ = ["default_registry"]
