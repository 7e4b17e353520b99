"""The embedded pybullet simulation of the cell: robot, scenes, objects, devices."""
