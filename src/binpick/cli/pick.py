"""``binpick pick --url URL BUNDLE``: ask a running ``binpick serve`` for a pick of a bundle's five images."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import get_args

from binpick.pipeline.config import PoseFormatName, RobotFrame

EPILOG = """examples:
  binpick pick --url http://127.0.0.1:8734 scene0
  binpick pick --url http://127.0.0.1:8734 scene0 --json > answer.json
  binpick pick --url http://cell:8734 --token s3cret scene0 --report pick.html --png
"""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pick",
        help="ask a running 'binpick serve' for a pick of a bundle's images",
        description="Send a bundle's five images (photometric/0..2, stereo/left, stereo/right) to a pick "
        "service and print the grasp it answers.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("bundle", type=Path, help="bundle folder whose five images are sent")
    p.add_argument("--url", default="http://127.0.0.1:8734", help="the service (default: http://127.0.0.1:8734)")
    p.add_argument("--token", help="sent as 'Authorization: Bearer TOKEN' (default: $BINPICK_TOKEN)")
    p.add_argument("--frame", choices=get_args(RobotFrame), default=None,
                   help="frame of the grasp's pose: base (the robot's, when the bundle is hand-eye calibrated), "
                        "world or camera (default: the server's)")
    p.add_argument("--pose-format", choices=("vectors", *get_args(PoseFormatName)), default=None,
                   help="form of the grasp's pose: vectors (position, approach, closing) or a 4x4 matrix, quaternion "
                        "(xyzw), rotation vector or ZYX Euler angles with the position (default: the server's)")
    p.add_argument("--png", action="store_true", help="send five PNG files rather than one .npz")
    p.add_argument("--json", action="store_true", help="print the service's answer as JSON")
    p.add_argument("--out", type=Path, help="also write the answer to this JSON file")
    p.add_argument("--report", type=Path, help="also fetch the pick's HTML report to this file")
    p.add_argument("--timeout", type=float, default=120.0, help="seconds to wait for the answer (default: 120)")
    p.set_defaults(func=run)


def _vec(v: object) -> str:
    return "(" + ", ".join(f"{float(x):.1f}" for x in v) + ")" if isinstance(v, list) else "?"  # type: ignore[union-attr]


def summary(answer: dict) -> str:
    """The answer as a few lines a person reads."""
    lines = [f"  pick      {answer.get('id')}  ({answer.get('frame')} frame)"]
    g = answer.get("grasp")
    if answer.get("ok") and g:
        lines.append(f"  grasp     at {_vec(g.get('position_mm'))} mm, approach {_vec(g.get('approach'))}, "
                     f"opening {g.get('opening_mm', float('nan')):.1f} mm")
        pose = g.get("pose") or {}
        values = ", ".join(f"{k} {_vec(v)}" for k, v in pose.items() if k not in ("frame", "format", "matrix"))
        if pose:
            lines.append(f"  pose      {pose.get('frame')} frame, {pose.get('format')}: {values or 'matrix in --json'}")
    else:
        lines.append(f"  nothing to pick: {answer.get('reason')}")
    st = answer.get("server_timings", {})
    lines.append(f"  latency   {st.get('total_s', float('nan')):.2f} s at the server "
                 f"(pipeline {st.get('pipeline_s', float('nan')):.2f} s, queue {st.get('queue_wait_s', 0):.2f} s)")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from binpick.client import PickClient
    from binpick.io import load_bundle
    from binpick.io.atomic import write_text_atomic

    scene = load_bundle(args.bundle)
    with PickClient(args.url, token=args.token, timeout=args.timeout) as client:
        answer = client.pick(scene, frame=args.frame, pose_format=args.pose_format,
                             encoding="png" if args.png else "npz")
        report = client.report(answer["id"]) if args.report else None
    if args.out:
        write_text_atomic(args.out, json.dumps(answer, indent=1) + "\n")
    if report is not None:
        write_text_atomic(args.report, report)
    print(json.dumps(answer, indent=1) if args.json else summary(answer))
    if args.report:
        print(f"wrote {args.report}", file=sys.stderr)
    return 0 if answer.get("ok") else 1
