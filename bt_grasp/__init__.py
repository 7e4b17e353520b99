"""bt-grasp: a behaviour-tree task executive for selective robotic grasping.

Subpackages follow the stages of a pick: ``tree`` (the executive),
``perception``, ``detection``, ``grasping``, ``collision``, ``kinematics`` and
``motion``.  Algorithms are plain functions and classes over numpy data; they
import neither the behaviours nor the hardware layer.
"""

__version__ = "0.1.0"
