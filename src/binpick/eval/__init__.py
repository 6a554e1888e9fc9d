"""Evaluation against ground truth: per-stage metrics, scenes executed in physics, runs at scale on Dask."""

from binpick.eval.metrics import needle_errors, pick_errors, stereo_errors, target_truth
from binpick.eval.runner import done_tasks, read_rows, run_eval
from binpick.eval.scenario import EvalSpec, clear_bin, evaluate_scene

__all__ = [
    "EvalSpec",
    "clear_bin",
    "done_tasks",
    "evaluate_scene",
    "needle_errors",
    "pick_errors",
    "read_rows",
    "run_eval",
    "stereo_errors",
    "target_truth",
]
