"""Write docs/EVALUATION.md from the outputs of ``binpick eval`` (``make evaluation`` runs all of it).

Usage: ``.venv/bin/python docs/make_evaluation.py EVAL_DIR [CLEARING_DIR] > docs/EVALUATION.md``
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
    ev = Path(argv[0])
    df = load(ev / "results.csv")
    rows = summarise(df)
    for name in ("success", "errors", "stage_times"):
        if (ev / f"{name}.png").is_file():
            shutil.copy(ev / f"{name}.png", IMG / f"eval_{name}.png")
    scenes = df.drop_duplicates(["seed", "objects"])
    out = [
        "# Evaluation",
        "",
        "Every row below is measured, by the commands shown, on simulated piles: each scene is rendered "
        "(Mitsuba 3, 640 × 480), the pipeline plans a grasp with each strategy, and the grasp is executed by "
        "a parallel-jaw hand in MuJoCo (approach, close, lift 100 mm, hold 1 s). A pick succeeds when the "
        "target stays between the fingers and no other part comes with it. Regenerate with `make evaluation` "
        "(`EVAL_SCENES=200 make evaluation` for the issue's 200 piles).",
        "",
        "```",
        f"binpick eval --scenes {len(scenes)} --objects {','.join(map(str, sorted(df['objects'].unique())))} "
        f"--strategy {','.join(sorted(df['strategy'].unique()))} --out {ev}",
        "```",
        "",
        summary_markdown(rows),
        "",
        "- success: the part was lifted and held; collision: the hand touched a neighbour or the bin before "
        "closing; no target: no region passed target selection; no grasp: a target, but every legal "
        "configuration collides in the elevation map.",
        "- attitude and centre height errors are those of the part the target region shows (ground truth).",
        "",
        "![success by strategy](img/eval_success.png)",
        "",
        "![errors](img/eval_errors.png)",
        "",
        "![stage times](img/eval_stage_times.png)",
    ]
    if len(argv) > 1 and (Path(argv[1]) / "clearing.csv").is_file():
        c = pd.read_csv(Path(argv[1]) / "clearing.csv")
        c = c[c["picked"].notna()]
        rate = 100 * c["picked"].sum() / max(c["objects"].sum(), 1)
        out += [
            "",
            "## Bin clearing",
            "",
            "```",
            f"binpick eval --clear --scenes {len(c)} --objects {int(c['objects'].iloc[0]) if len(c) else 10} "
            f"--strategy {c['strategy'].iloc[0] if len(c) else 'ring3d'} --out {argv[1]}",
            "```",
            "",
            f"Pick, remove the lifted part, re-render, replan, until the bin is empty or three picks in a row fail: "
            f"**{int(c['picked'].sum())} of {int(c['objects'].sum())} parts** cleared over {len(c)} bins "
            f"({rate:.1f} %), in {int(c['attempts'].sum())} attempts.",
        ]
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
