"""The pieces of :func:`bt_grasp.tree.loader.load_tree`, one concern a module.

* :mod:`~bt_grasp.tree.loading.model`: what the phases pass each other (node
  definitions, scopes) and what loading returns (:class:`NodeInfo`,
  :class:`LoadedTree`);
* :mod:`~bt_grasp.tree.loading.reading`: files, YAML marks, the file's
  top-level keys and its initial blackboard values; the diagnostics collected;
* :mod:`~bt_grasp.tree.loading.kinds`: the node kinds and the attributes of
  composites and decorators;
* :mod:`~bt_grasp.tree.loading.params`: parameter declarations, their binding
  to the values given, and ``$name`` substitution;
* :mod:`~bt_grasp.tree.loading.nodes`: node definitions and their attributes
  (composites, decorators, behaviours, subtree includes);
* :mod:`~bt_grasp.tree.loading.dataflow`: the static data flow of blackboard keys;
* :mod:`~bt_grasp.tree.loading.building`: the py_trees objects.
"""
