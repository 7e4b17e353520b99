"""Tools: what assembles a cell, a tree and an executor, and runs them.

``cli`` (the ``bt-grasp`` command), ``bench`` (benches of many attempts),
``scenario`` (fault-injection scenarios and the soak), ``datasets`` (data sets
generated in the simulated cell), ``perf`` (the timing table), ``executor``
(where tasks run: local processes or Ray) and ``model_card`` (the card beside a
trained weights file).  This is the top layer: it may use the engine, the
devices (``hal``) and the leaves (``behaviours``); nothing below imports it.
"""
