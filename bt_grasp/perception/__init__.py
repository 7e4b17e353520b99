"""Perception: point clouds from depth, outlier removal, downsampling."""

from bt_grasp.perception.cloud import crop_box, depth_to_points, voxel_downsample

__all__ = ["crop_box", "depth_to_points", "voxel_downsample"]
