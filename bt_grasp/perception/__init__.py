"""Perception: depth repair, point clouds from depth, outlier removal, normals, downsampling."""

from bt_grasp.perception.cloud import (
    ObjectCloud,
    crop_box,
    depth_to_points,
    estimate_normals,
    frame_cloud,
    object_cloud,
    remove_outliers,
    voxel_downsample,
)
from bt_grasp.perception.depth import fill_depth_holes

__all__ = ["ObjectCloud", "crop_box", "depth_to_points", "estimate_normals", "fill_depth_holes", "frame_cloud", "object_cloud", "remove_outliers",
           "voxel_downsample"]
