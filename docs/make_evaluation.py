"""Write docs/EVALUATION.md from the outputs of ``binpick eval`` (``make evaluation`` runs all of it).

Usage: ``.venv/bin/python docs/make_evaluation.py EVAL_DIR... > docs/EVALUATION.md``

A folder with ``results.csv`` is a comparison of strategies, one with ``clearing.csv`` a bin-clearing run.
The page is made of these folders and of tracked notes only, so the same folders give the same page byte
for byte: ``docs/evaluation/intro.md`` opens it, ``docs/evaluation/columns.md`` follows the strategy
tables, ``docs/evaluation/clearing.md`` opens the clearing section, and ``docs/evaluation/NAME.md``, when
it exists, is printed under the section of the folder named ``NAME``.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
IMG = DOCS / "img"
NOTES = DOCS / "evaluation"


def note(name: str) -> list[str]:
    """The tracked note ``docs/evaluation/NAME.md`` as lines to print, with a blank line before; none if absent."""
    path = NOTES / f"{name}.md"
    return ["", path.read_text().strip()] if path.is_file() else []


def strategy_section(ev: Path, k: int) -> list[str]:
    """A comparison of strategies: its command, its table and its plots."""
    import pandas as pd

    from binpick.eval.summary import load, summarise, summary_markdown

    df = load(ev / "results.csv")
    rows = summarise(df)
    scenes = df.drop_duplicates(["seed", "objects"])
    recorded = df.get("options", pd.Series(dtype=str)).dropna()
    opts = sorted({o for text in recorded for o in str(text).split(",") if o})
    rigs = sorted({o for text in df.get("rig", pd.Series(dtype=str)).dropna() for o in str(text).split(",") if o})
    flags = "".join(f" --set rig.{o}" for o in rigs) + "".join(f" --set {o}" for o in opts)
    joined = ",".join(opts)
    model = str(df["model"].iloc[0]) if "model" in df and len(df) else "torus"
    if model != "torus":
        flags = f" --model {model}" + flags
    calibrated = "cameras" in df and bool((df["cameras"].astype(str) == "calibrated").any())
    if "," in model:
        title = f"A mixed bin of the catalogue's {', '.join(f'`{m}`' for m in model.split(','))}"
    elif model != "torus":
        title = f"The catalogue's `{model}`"
    elif calibrated:
        flags += " --calibrated"
        title = "Cameras calibrated from each pile's boards, the grasp executed through the hand-eye base"
    elif projector := next((o.split("=", 1)[1] for o in rigs if o.startswith("projector=")), None):
        matcher = "the rounds matcher" if "stereo.matcher=full" in joined else "the semi-global matcher"
        title = f"The stereo pair under the `{projector}` projector, {matcher}"
    elif "preset=realistic" in rigs:
        title = "A realistic rig: near lamps, vignetting, a response curve, 8 or 12 bits"
    elif "segment.max_targets=1" in joined and "segment.stereo_normals=False" in joined:
        title = "One target per scene from photometric stereo alone, as the paper"
    elif "segment.max_targets=1" in joined:
        title = "One target per scene, as the paper (`segment.max_targets=1`)"
    else:
        title = "binpick's defaults: up to four target regions tried in turn, stereo normals in shadow"
    first = int(scenes["seed"].min()) if len(scenes) else 0
    if first and model != "torus":  # a part's fresh range beside its seeds 0-39
        title += f", seeds {first}–{int(scenes['seed'].max())}"
    suffix = f"_{k}" if k else ""
    for name in ("success", "errors", "stage_times") if not k else ("success",):  # the pictures the page shows
        if (ev / f"{name}.png").is_file():
            shutil.copy(ev / f"{name}.png", IMG / f"eval_{name}{suffix}.png")
    seed_flag = f" --first-seed {first}" if first else ""
    out = [
        "",
        f"## {title}",
        "",
        "```",
        f"binpick eval --scenes {len(scenes)} --objects {','.join(map(str, sorted(df['objects'].unique())))} "
        f"--strategy {','.join(sorted(df['strategy'].unique()))}{flags}{seed_flag} --out {ev}",
        "```",
        "",
        summary_markdown(rows),
        "",
        f"![success by strategy](img/eval_success{suffix}.png)",
    ]
    if calibrated:
        out += ["", calibration_line(scenes)]
    if model != "torus":
        out += ["", part_line(df, mixed="," in model)]
    out += note(ev.name)
    if not k:
        out += ["", f"![errors](img/eval_errors{suffix}.png)", "", f"![stage times](img/eval_stage_times{suffix}.png)"]
    return out


def calibration_line(scenes) -> str:
    """How far each pile's calibration lay from the simulator's truth (results.csv's ``cal_*`` columns)."""
    import numpy as np

    def spread(col: str, unit: str, digits: int = 2) -> str:
        v = scenes[col].astype(float).to_numpy()
        p90 = np.percentile(v, 90)
        return f"median {np.median(v):.{digits}f} {unit}, 90th percentile {p90:.{digits}f}, worst {v.max():.{digits}f}"

    over = int((scenes[["cal_camera_mm", "cal_stereo_mm"]].astype(float).max(axis=1) > 0.5).sum())
    return (
        f"The calibration against the simulator's truth, over the {len(scenes)} piles' board sets: the photometric "
        f"camera's world pose {spread('cal_camera_mm', 'mm')} ({spread('cal_camera_deg', '°', 3)}); the worse "
        f"stereo camera's {spread('cal_stereo_mm', 'mm')}; the robot base {spread('cal_base_mm', 'mm')} "
        f"({spread('cal_base_deg', '°', 3)}). A camera lies more than 0.5 mm off in {over} of the {len(scenes)} piles."
    )


def part_line(df, *, mixed: bool) -> str:
    """A mesh part's attitude and centre errors over the targets (modulo its symmetry), and on a mixed bin
    how often the target's class was named right (results.csv's ``err_*`` columns)."""
    import numpy as np

    att = df["err_attitude_deg"].astype(float).dropna().to_numpy() if "err_attitude_deg" in df else np.zeros(0)
    pos = df["err_position_mm"].astype(float).dropna().to_numpy() if "err_position_mm" in df else np.zeros(0)
    if not len(att):
        return "No target's attitude was measured."
    line = (
        f"Over the {len(att)} targets, modulo the part's symmetry: attitude {np.median(att):.2f}° median, "
        f"{np.percentile(att, 90):.2f}° at the 90th percentile, {att.max():.1f}° at worst"
    )
    if len(pos):
        line += (f"; the part's centre {np.median(pos):.2f} mm off at the median, "
                 f"{np.percentile(pos, 90):.2f} mm at the 90th")
    line += "."
    if mixed and "err_class_correct" in df:
        c = df["err_class_correct"].astype(float).dropna()
        line += f" The target's class was named right for {int(c.sum())} of {len(c)} ({100 * c.mean():.1f} %)."
    return line


def command(cdir: Path, f: dict) -> str:
    """The clearing run's command, with the ``--set`` options and rig settings its bins recorded."""
    import pandas as pd

    model = f" --model {f['model']}" if f["model"] != "torus" else ""
    bins = pd.read_csv(cdir / "clearing.csv")

    def recorded(column: str) -> list[str]:
        texts = bins[column].dropna() if column in bins else []
        return sorted({o for text in texts for o in str(text).split(",") if o})

    flags = "".join(f" --set rig.{o}" for o in recorded("rig")) + "".join(f" --set {o}" for o in recorded("options"))
    return (
        f"binpick eval --clear --scenes {f['bins']} --objects {f['objects']} --strategy {f['strategy']}{model}{flags} "
        f"--first-seed {f['first_seed']} --out {cdir}"
    )


def clearing_section(dirs: list[Path]) -> list[str]:
    """The clearing runs side by side, then each one's command and its failed attempts, explained."""
    from binpick.eval.summary import clearing_figures

    figs = [(d, clearing_figures(d)) for d in dirs]
    out = ["", "## Bin clearing", *note("clearing"), ""]
    out += [
        "| run | part | strategy | seeds | bins | cleared | attempts a part | empty closes | unexplained |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for d, f in figs:
        out.append(
            f"| {d.name} | {f['model']} | {f['strategy']} | {f['first_seed']}–{f['last_seed']} | {f['bins']} | "
            f"{f['picked']} of {f['parts']} ({f['cleared_pct']:.1f} %) | {f['attempts_per_part']:.2f} | "
            f"{f['empty']} | {f['unexplained']} |"
        )
    for d, f in figs:
        out += ["", f"### {d.name}", "", "```", command(d, f), "```"]
        out += note(d.name)
        a = f["attempt_rows"]
        if not len(a):
            continue
        failed = a[a["lifted"].astype(str) != "True"].copy()
        # in bin and attempt order, whatever order the bins finished in
        failed = failed.assign(_s=failed["seed"].astype(int), _a=failed["attempt"].astype(int))
        failed = failed.sort_values(["_s", "_a"])
        if not len(failed):
            out += ["", "Every attempt lifted its part (clearing_attempts.csv)."]
            continue
        out += ["", f"The {len(failed)} attempts that failed (clearing_attempts.csv; `why` from its columns):"]
        for r in failed.to_dict("records"):
            touched = "the hand touched a neighbour or the bin before closing; " if str(r["collided"]) == "True" else ""
            why = f" — {r['why']}" if r.get("why") else ""
            left = int(r["parts_left"])
            out.append(
                f"- bin {r['seed']}, attempt {r['attempt']} ({left} part{'s' if left > 1 else ''} left): "
                f"{touched}{r['reason']}{why}"
            )
    return out


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    dirs = [Path(a) for a in argv]
    missing = [str(d) for d in dirs if not (d / "results.csv").is_file() and not (d / "clearing.csv").is_file()]
    if missing:
        print(f"make_evaluation: no results.csv or clearing.csv in {', '.join(missing)}", file=sys.stderr)
        return 2
    results = [d for d in dirs if (d / "results.csv").is_file()]
    clearing = [d for d in dirs if (d / "clearing.csv").is_file()]
    out = ["# Evaluation", *note("intro")]
    for k, ev in enumerate(results):
        out += strategy_section(ev, k)
    if results:
        out += note("columns")
    if clearing:
        out += clearing_section(clearing)
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
