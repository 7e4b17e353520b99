"""Perception: point clouds from depth, outlier removal, downsampling."""

from bt_grasp.perception.cloud import crop_box, voxel_downsample

__all__ = ["crop_box", "voxel_downsample"]
