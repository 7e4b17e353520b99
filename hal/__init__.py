"""Hardware abstraction layer: the arm, gripper and camera interfaces and their backends.

The interfaces, the simulated pybullet cell (``hal.sim``), the real drivers
(``hal.real``) and fault injection live here.  Nothing above this package
imports pybullet or a device driver.
"""
