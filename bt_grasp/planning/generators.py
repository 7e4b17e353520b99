"""The engine's grasp generators, each a :class:`~bt_grasp.planning.registry.GraspPlanner`.

* :class:`GGCNNPlanner` (``ggcnn``): the thesis' planar pipeline: GG-CNN on a
  300x300 depth window centred on the target's mask, the live depth on the
  mask and the empty table elsewhere; top-down grasps at the quality map's
  best local maxima.
* :class:`GeometricSampler` (``geometric``): GPD-style hands around the
  object cloud's normals (:func:`bt_grasp.grasping.sixdof.sample_grasps`).
* :class:`LearnedSampler` (``learned``): the conditional VAE's proposals put
  through the geometric hand test (:class:`bt_grasp.grasping.vae.GraspVAESampler`).

Each loads what it needs (weights, compiled kernels) when it is built, so
that a call does only the computation.  Their options, with their one
default each, are declared where they are registered (:mod:`bt_grasp.planning`).
"""

from __future__ import annotations

from scipy import ndimage

from bt_grasp.grasping import GraspSet
from bt_grasp.grasping.planar import (
    WINDOW,
    crop_window,
    grasp_maps,
    inpaint_depth,
    local_maxima,
    network_input,
    planar_grasps,
    plane_depth,
    selective_depth,
    window_on_mask,
)
from bt_grasp.grasping.sixdof import SamplerParams, sample_grasps
from bt_grasp.perception import frame_cloud
from bt_grasp.errors import ErrorCode, PlanningFailed
from bt_grasp.grasping import GraspObservation


class GGCNNPlanner:
    """Top-down grasps from GG-CNN, the ``top_k`` best local maxima of its quality map.

    With a mask in the observation the window is centred on it, GG-CNN sees
    the live depth on the mask and the empty table elsewhere (computed from
    ``table_z``), and grasp centres are kept on the mask (and ``mask_margin``
    pixels around it); without one the window is the image's centre.

    Args:
        weights: GG-CNN weights file (``bt-grasp train ggcnn``).
        top_k: grasps returned, best first.
        min_quality: least smoothed quality of a grasp.
        depth_offset: how far below the grasped surface the TCP goes, metres.
        table_z: height of the table top in the base frame, metres.
        mask_margin: pixels around the mask where a grasp centre may also lie.
        peak_distance: least distance between two grasp centres, pixels of the window (local maxima's ``min_distance``).
    """

    def __init__(self, *, weights: str, top_k: int, min_quality: float, depth_offset: float, table_z: float, mask_margin: int,
                 peak_distance: int):
        import torch

        from bt_grasp.grasping.ggcnn import InferenceGGCNN, load_ggcnn

        self.model = InferenceGGCNN(load_ggcnn(weights)).to(memory_format=torch.channels_last)
        self._torch = torch
        self.top_k, self.min_quality, self.depth_offset = top_k, min_quality, depth_offset
        self.table_z, self.mask_margin, self.peak_distance = table_z, mask_margin, peak_distance

    def __call__(self, observation: GraspObservation) -> GraspSet:
        observation.require("ggcnn", "frame")
        frame, mask = observation.frame, observation.mask
        K, depth = frame.intrinsics.matrix, frame.depth
        if min(depth.shape) < WINDOW:
            raise PlanningFailed(ErrorCode.CAMERA_FAULT, f"the camera's {depth.shape[0]}x{depth.shape[1]} image is smaller than GG-CNN's "
                                                         f"{WINDOW}x{WINDOW} window")
        if mask is not None:
            if not mask.any():
                raise PlanningFailed(ErrorCode.DETECTION_MISS, "the target's mask is empty")
            window = window_on_mask(mask)
            K_window = K.copy()
            K_window[:2, 2] -= (window.left, window.top)
            empty = plane_depth((window.size, window.size), K_window, frame.T_base_cam, self.table_z)  # I_0 of the window only
            crop = selective_depth(window.crop(depth), empty, window.crop(mask))
        else:
            window = crop_window(depth.shape, depth.shape[0] / 2, depth.shape[1] / 2)
            crop = window.crop(depth)
        try:
            crop = inpaint_depth(crop)
        except ValueError as exc:
            raise PlanningFailed(ErrorCode.CAMERA_FAULT, f"no usable depth in the GG-CNN window: {exc}") from None
        torch = self._torch
        x = torch.from_numpy(network_input(crop)[None, None]).contiguous(memory_format=torch.channels_last)
        with torch.inference_mode():
            raw = self.model(x)[0].contiguous().numpy()
        quality, angle, width_px = grasp_maps(raw, window.size)
        if mask is not None:  # grasps on the object only: GG-CNN may still see a weak grasp in the flat table around it
            keep = window.crop(mask)
            quality = quality * (ndimage.binary_dilation(keep, iterations=self.mask_margin) if self.mask_margin else keep)  # (iterations=0 dilates without end)
        peaks = local_maxima(quality, self.top_k, min_distance=self.peak_distance, threshold=self.min_quality)
        grasps = planar_grasps(peaks, quality, angle, width_px, crop, window, K, frame.T_base_cam, self.table_z, self.depth_offset)
        if len(grasps) == 0:
            raise PlanningFailed(ErrorCode.NO_GRASP, f"GG-CNN found no grasp above quality {self.min_quality}")
        return grasps.of_object(frame_cloud(frame, mask, stride=2) if mask is not None else None)


class GeometricSampler:
    """6-DoF hands around the object cloud's normals, kept where the closing region holds the object and it fits.

    Args:
        samples: surface points tried.
        min_points: fewest object points between the pads.
        shallow: metres short of the surface point where hands are also tried (and half as far), besides the usual
            depths beyond it (:attr:`SamplerParams.depths`); 0: none.
        budget: seconds of sampling before it returns what it has (0: no limit; wall clock, so not deterministic).
    """

    def __init__(self, *, samples: int, min_points: int, shallow: float, budget: float):
        depths = SamplerParams.depths if shallow <= 0 else (-shallow, -shallow / 2, *SamplerParams.depths)
        self.params = SamplerParams(samples=samples, min_points=min_points, depths=depths, budget=budget or None)

    def __call__(self, observation: GraspObservation) -> GraspSet:
        observation.require("geometric", "frame", "cloud", "normals")
        grasps = sample_grasps(observation.cloud, observation.normals, observation.frame.T_base_cam[:3, 3], observation.rng(), self.params)
        if len(grasps) == 0:
            raise PlanningFailed(ErrorCode.NO_GRASP, "no hand fits the object's cloud")
        return grasps.of_object(observation.cloud)


class LearnedSampler:
    """6-DoF grasps decoded by the conditional VAE from the object's cloud, through the geometric hand test.

    Args:
        weights: the sampler's weights (``bt-grasp train sampler``).
        samples: grasps decoded from the prior.
        min_points: fewest object points between the pads.
        shallow: metres back along the approach where each decoded hand is also tried (and half as far); 0: none.
    """

    def __init__(self, *, weights: str, samples: int, min_points: int, shallow: float):
        from bt_grasp.grasping.vae import GraspVAESampler

        self.sampler = GraspVAESampler(weights)
        self.samples, self.min_points, self.shallow = samples, min_points, shallow

    def __call__(self, observation: GraspObservation) -> GraspSet:
        observation.require("learned", "frame", "cloud", "normals")
        grasps = self.sampler.sample(observation.cloud, observation.normals, observation.frame.T_base_cam[:3, 3], self.samples,
                                     observation.rng(), self.min_points, self.shallow)
        if len(grasps) == 0:
            raise PlanningFailed(ErrorCode.NO_GRASP, "no decoded hand fits the object's cloud")
        return grasps.of_object(observation.cloud)

