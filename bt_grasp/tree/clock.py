"""The clocks the runner ticks against (defined in :mod:`bt_grasp.clock`, outside the tree
package, so that the devices can use them without the tree engine)."""

from bt_grasp.clock import Clock, SimulatedClock, WallClock

__all__ = ["Clock", "SimulatedClock", "WallClock"]
