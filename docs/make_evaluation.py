"""Write docs/EVALUATION.md from the outputs of ``binpick eval`` (``make evaluation`` runs all of it).

Usage: ``.venv/bin/python docs/make_evaluation.py EVAL_DIR [ONE_TARGET_DIR] [CLEARING_DIR] > docs/EVALUATION.md``
(a folder with ``clearing.csv`` is the bin-clearing run, one with ``results.csv`` a comparison of strategies;
a ``NOTE.md`` in a folder is printed under its section).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

IMG = Path(__file__).resolve().parent / "img"


def main(argv: list[str]) -> int:
    import pandas as pd

    from binpick.eval.summary import load, summarise, summary_markdown

    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    results = [Path(a) for a in argv if (Path(a) / "results.csv").is_file()]
    clearing = [Path(a) for a in argv if (Path(a) / "clearing.csv").is_file()]
    out = [
        "# Evaluation",
        "",
        "Every figure below is measured, by the commands shown, on simulated piles: each scene is rendered "
        "(Mitsuba 3, 640 × 480, 16 samples per pixel, sensor noise on), the pipeline plans a grasp with each "
        "strategy, and the grasp is executed by a parallel-jaw hand in MuJoCo (approach along the planned "
        "direction from 100 mm back, close, lift 100 mm, hold 1 s). A pick succeeds when the target stays "
        "between the fingers and no other part comes with it. Regenerate everything with `make evaluation` "
        "(`EVAL_SCENES=200 make evaluation` for the issue's 200 piles; the runs resume where they stopped).",
    ]
    for k, ev in enumerate(results):
        df = load(ev / "results.csv")
        rows = summarise(df)
        scenes = df.drop_duplicates(["seed", "objects"])
        recorded = df.get("options", pd.Series(dtype=str)).dropna()
        opts = sorted({o for text in recorded for o in str(text).split(",") if o})
        flags = "".join(f" --set {o}" for o in opts)
        joined = ",".join(opts)
        if "segment.max_targets=1" in joined and "segment.stereo_normals=False" in joined:
            title = "One target per scene from photometric stereo alone, as the paper"
        elif "segment.max_targets=1" in joined:
            title = "One target per scene, as the paper (`segment.max_targets=1`)"
        else:
            title = "binpick's defaults: up to four target regions tried in turn, stereo normals in shadow"
        suffix = f"_{k}" if k else ""
        for name in ("success", "errors", "stage_times"):
            if (ev / f"{name}.png").is_file():
                shutil.copy(ev / f"{name}.png", IMG / f"eval_{name}{suffix}.png")
        out += [
            "",
            f"## {title}",
            "",
            "```",
            f"binpick eval --scenes {len(scenes)} --objects {','.join(map(str, sorted(df['objects'].unique())))} "
            f"--strategy {','.join(sorted(df['strategy'].unique()))}{flags} --out {ev}",
            "```",
            "",
            summary_markdown(rows),
            "",
            f"![success by strategy](img/eval_success{suffix}.png)",
        ]
        if (ev / "NOTE.md").is_file():  # provenance of a run made by another version
            out += ["", (ev / "NOTE.md").read_text().strip()]
        if not k:
            out += [
                "",
                f"![errors](img/eval_errors{suffix}.png)",
                "",
                f"![stage times](img/eval_stage_times{suffix}.png)",
            ]
    out += [
        "",
        "Columns: success — the part was lifted and held; collision — the hand touched a neighbour or the bin "
        "before closing; no target — no region passed target selection; no grasp — a target, but every legal "
        "configuration collides in the elevation map. The attitude and centre-height errors are those of the "
        "part the chosen target region shows, against ground truth; latency is the pipeline without rendering "
        "and calibration, on a machine busy with the other worker.",
    ]
    for cdir in clearing:
        c = pd.read_csv(cdir / "clearing.csv")
        c = c[c["picked"].notna()]
        rate = 100 * c["picked"].sum() / max(c["objects"].sum(), 1)
        out += [
            "",
            "## Bin clearing",
            "",
            "```",
            f"binpick eval --clear --scenes {len(c)} --objects {int(c['objects'].iloc[0]) if len(c) else 10} "
            f"--strategy {c['strategy'].iloc[0] if len(c) else 'ring3d'} --out {cdir}",
            "```",
            "",
            f"Pick, remove the lifted part, re-render, replan, until the bin is empty or three picks in a row fail: "
            f"**{int(c['picked'].sum())} of {int(c['objects'].sum())} parts** cleared over {len(c)} bins "
            f"({rate:.1f} %), in {int(c['attempts'].sum())} attempts.",
        ]
        if (cdir / "clearing_attempts.csv").is_file():
            a = pd.read_csv(cdir / "clearing_attempts.csv", keep_default_na=False)
            failed = a[a["lifted"].astype(str) != "True"]
            out += ["", f"The {len(failed)} attempts that failed (clearing_attempts.csv):" if len(failed) else
                    "No attempt failed (clearing_attempts.csv)."]
            touched = "the hand touched a neighbour or the bin before closing; "
            out += [
                f"- bin {r.seed}, attempt {r.attempt} ({r.parts_left} part{'s' if int(r.parts_left) > 1 else ''} "
                f"left): {touched if str(r.collided) == 'True' else ''}{r.reason}"
                for r in failed.itertuples()
            ]
        if (cdir / "NOTE.md").is_file():
            out += ["", (cdir / "NOTE.md").read_text().strip()]
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
