"""py_trees leaves of bt-grasp: thin, they read the blackboard, hand the work to a planner of the engine, poll, write back.

:func:`default_registry` gives a registry with every behaviour this package
ships; a user adds their own with ``registry.register(MyLeaf)``.
"""

from bt_grasp.tree.registry import Registry


def default_registry() -> Registry:
    """A new registry holding every behaviour that ships with bt-grasp.

    The modules of cell behaviours import the HAL's interfaces (not pybullet);
    they are imported here, when a registry is made.
    """
    import behaviours.oracle  # noqa: F401  (registers the simulator's oracle planner by name)
    from behaviours.cell import CELL_BEHAVIOURS
    from behaviours.generate import GenerateGrasps
    from behaviours.planar import PLANAR_BEHAVIOURS
    from behaviours.scripted import SCRIPTED
    from behaviours.sixdof import SIXDOF_BEHAVIOURS

    return Registry((*SCRIPTED, *CELL_BEHAVIOURS, GenerateGrasps, *PLANAR_BEHAVIOURS, *SIXDOF_BEHAVIOURS))


__all__ = ["default_registry"]
