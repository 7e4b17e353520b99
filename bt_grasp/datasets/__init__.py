"""Data sets generated in the simulated cell: grasp labels for GG-CNN, detection images."""
