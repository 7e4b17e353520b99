"""bt-grasp: a behaviour-tree task executive for selective robotic grasping.

Subpackages follow the stages of a pick: ``tree`` (the executive),
``perception``, ``detection``, ``grasping``, ``collision``, ``kinematics`` and
``motion``.  Algorithms are plain functions and classes over numpy data; they
import neither the behaviours nor the hardware layer.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    #: The installed distribution's version (one source: ``pyproject.toml``'s ``version``).
    __version__ = version("bt-grasp")
except PackageNotFoundError:  # imported from a source tree that was never installed (``pip install -e .`` installs it)
    __version__ = "0+unknown"
