"""Summaries of an evaluation: the table by strategy and pile size, and its plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from binpick.eval.attempt import EMPTY_CLOSE

__all__ = ["clearing_figures", "load", "summarise", "summary_markdown", "write_plots"]


def load(path: str | Path):
    """The results file as a DataFrame with numeric columns parsed."""
    import pandas as pd

    df = pd.read_csv(path)
    for c in ("target_found", "grasp_found", "lifted", "collided"):
        # a scene that raised has only its error: it counts as no pick
        df[c] = df[c].astype(str).str.lower().eq("true") if c in df else False
    return df


def clearing_figures(out: str | Path) -> dict:
    """A clearing run's totals from ``out/clearing.csv`` and ``out/clearing_attempts.csv``.

    Returns
    -------
    dict
        ``model``, ``strategy``, ``objects``, ``first_seed``, ``last_seed``, ``bins``, ``parts``, ``picked``,
        ``cleared_pct``, ``attempts``, ``attempts_per_part`` (attempts over parts picked), ``empty`` (executed
        grasps that closed on air), ``unexplained`` (of those, the ones whose columns show no cause,
        :func:`binpick.eval.attempt.explain`) and ``attempt_rows`` (the attempts, a DataFrame of strings).
    """
    import pandas as pd

    out = Path(out)
    c = pd.read_csv(out / "clearing.csv")
    c = c[c["picked"].notna()] if "picked" in c else c.iloc[:0]
    path = out / "clearing_attempts.csv"
    a = pd.read_csv(path, keep_default_na=False) if path.is_file() else pd.DataFrame()
    reason = a["reason"].astype(str) if "reason" in a else pd.Series([""] * len(a), dtype=str)
    why = a["why"].astype(str) if "why" in a else pd.Series([""] * len(a), dtype=str)
    empty = reason.str.startswith(EMPTY_CLOSE)
    picked, parts, attempts = int(c["picked"].sum()), int(c["objects"].sum()), int(c["attempts"].sum())
    return {
        "model": str(c["model"].iloc[0]) if len(c) else "torus",
        "strategy": str(c["strategy"].iloc[0]) if len(c) else "ring3d",
        "objects": int(c["objects"].iloc[0]) if len(c) else 10,
        "first_seed": int(c["seed"].min()) if len(c) else 0,
        "last_seed": int(c["seed"].max()) if len(c) else 0,
        "bins": len(c),
        "parts": parts,
        "picked": picked,
        "cleared_pct": 100.0 * picked / max(parts, 1),
        "attempts": attempts,
        "attempts_per_part": attempts / max(picked, 1),
        "empty": int(empty.sum()),
        "unexplained": int((empty & (why.eq("") | why.str.startswith("unexplained"))).sum()),
        "attempt_rows": a,
    }


def summarise(df) -> list[dict]:
    """Per strategy (and pile size): pick success, collision, no-target, errors and times."""
    import warnings

    warnings.filterwarnings("ignore", "All-NaN slice", RuntimeWarning)
    rows = []
    for (strategy, objects), g in df.groupby(["strategy", "objects"], sort=True):
        # rates are over every scene, one that raised counting as a failed pick; errors only where measured
        ok = g[g["error"].isna()] if "error" in g else g
        rows.append(
            {
                "strategy": strategy,
                "objects": int(objects),
                "scenes": len(g),
                "success_pct": 100 * g["lifted"].mean(),
                "collision_pct": 100 * g["collided"].mean(),
                "no_target_pct": 100 * (~ok["target_found"]).sum() / len(g),
                "no_grasp_pct": 100 * (ok["target_found"] & ~ok["grasp_found"]).sum() / len(g),
                "attitude_median_deg": float(np.nanmedian(ok.get("err_attitude_deg", np.nan))),
                "centre_height_median_mm": float(np.nanmedian(np.abs(ok.get("err_centre_height_mm", np.nan)))),
                "position_median_mm": float(np.nanmedian(ok.get("err_position_mm", np.nan))),
                "latency_median_s": float(np.nanmedian(ok.get("t_latency", np.nan))),
                "errors": int(g["error"].notna().sum()) if "error" in g else 0,
            }
        )
    return rows


def summary_markdown(rows: list[dict]) -> str:
    """The summary as a Markdown table."""
    head = [
        "strategy",
        "parts",
        "scenes",
        "success %",
        "collision %",
        "no target %",
        "no grasp %",
        "attitude (deg, median)",
        "centre height (mm, median)",
        "latency (s, median)",
    ]
    keys = [
        "strategy",
        "objects",
        "scenes",
        "success_pct",
        "collision_pct",
        "no_target_pct",
        "no_grasp_pct",
        "attitude_median_deg",
        "centre_height_median_mm",
        "latency_median_s",
    ]
    fmt = lambda v: f"{v:.1f}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(fmt(r[k]) for k in keys) + " |" for r in rows]
    return "\n".join(lines)


def write_plots(df, out: str | Path) -> list[Path]:
    """Success by strategy and pile size, error histograms, stage times: PNGs in ``out``.

    ``df`` is a results table read by :func:`load`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    paths = []
    fig, ax = plt.subplots(figsize=(6, 3.5))
    sizes = sorted(df["objects"].unique())
    if len(sizes) == 1:  # one pile density: a bar per strategy, its rate written on it
        rate = df.groupby("strategy")["lifted"].mean() * 100
        bars = ax.bar(rate.index, rate.values, color="#4477aa")
        ax.bar_label(bars, labels=[f"{v:.1f} %" for v in rate.values])
        ax.set_xlabel(f"strategy ({sizes[0]} parts per pile, {df.drop_duplicates(['seed']).shape[0]} piles)")
        ax.set_title("Pick success by strategy")
    else:
        for strategy, g in df.groupby("strategy"):
            s = g.groupby("objects")["lifted"].mean() * 100
            ax.plot(s.index, s.values, marker="o", label=strategy)
        ax.set_xlabel("parts in the pile")
        ax.legend()
        ax.set_title("Pick success by strategy and pile density")
    ax.set_ylabel("picks that lifted the part (%)")
    ax.set_ylim(0, 105)
    fig.tight_layout()
    paths.append(out / "success.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    for ax, col, label in (
        (axes[0], "err_attitude_deg", "attitude error (deg)"),
        (axes[1], "err_centre_height_mm", "height error of the part centre (mm)"),
    ):
        if col in df:
            v = df.drop_duplicates(["seed", "objects"])[col].dropna()
            ax.hist(np.abs(v), bins=30, color="#4477aa")
        ax.set_xlabel(label)
        ax.set_ylabel("scenes")
    fig.tight_layout()
    paths.append(out / "errors.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    stages = [
        c
        for c in (
            "t_photometric",
            "t_stereo",
            "t_elevation",
            "t_segmentation",
            "t_detailed_needle_map",
            "t_egi",
            "t_grasp",
        )
        if c in df
    ]
    if stages:
        fig, ax = plt.subplots(figsize=(7, 3.2))
        ax.boxplot([df[c].dropna() * 1000 for c in stages], tick_labels=[c[2:] for c in stages], showfliers=False)
        ax.set_ylabel("ms")
        ax.set_title("Stage times")
        plt.setp(ax.get_xticklabels(), rotation=20)
        fig.tight_layout()
        paths.append(out / "stage_times.png")
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)
    return paths
