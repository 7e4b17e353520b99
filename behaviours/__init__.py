"""py_trees leaves of bt-grasp: thin, they read the blackboard, call bt_grasp or hal, write back.

:func:`default_registry` gives a registry with every behaviour this package
ships; a user adds their own with ``registry.register(MyLeaf)``.
"""

from bt_grasp.tree.registry import Registry


def default_registry() -> Registry:
    """A new registry holding every behaviour that ships with bt-grasp."""
    from behaviours.scripted import SCRIPTED

    return Registry(SCRIPTED)


__all__ = ["default_registry"]
