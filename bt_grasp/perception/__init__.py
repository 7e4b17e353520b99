"""Perception: point clouds from depth, outlier removal, normals, downsampling."""

from bt_grasp.perception.cloud import crop_box, depth_to_points, estimate_normals, remove_outliers, voxel_downsample

__all__ = ["crop_box", "depth_to_points", "estimate_normals", "remove_outliers", "voxel_downsample"]
