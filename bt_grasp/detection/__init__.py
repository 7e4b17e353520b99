"""Detection: the detector interface and the compact RGB-D detector trained on synthetic images."""

from bt_grasp.detection.detector import Detection, Detector, SegmentationDetector

__all__ = ["Detection", "Detector", "SegmentationDetector"]
