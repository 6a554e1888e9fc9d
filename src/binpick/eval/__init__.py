"""Evaluation against ground truth: per-stage metrics, and evaluation at scale."""

from binpick.eval.metrics import needle_errors, pick_errors, stereo_errors, target_truth

__all__ = ["needle_errors", "pick_errors", "stereo_errors", "target_truth"]
