"""A robot cell's loop over HTTP: clear a simulated bin by asking ``binpick serve`` for every pick.

The cell images the bin (Mitsuba 3 renders it), posts the five images to the service, carries the
answered grasp out with the simulated hand (MuJoCo), takes the lifted part away, and images the bin
again, until the bin is empty or three picks in a row fail. The service never sees the simulator: it
gets images and gives a grasp, as it would from real cameras.

usage::

    python docs/examples/clear_bin_over_http.py                       # starts its own server
    python docs/examples/clear_bin_over_http.py --objects 6 --width 640 --height 480 --spp 32
    python docs/examples/clear_bin_over_http.py --url http://127.0.0.1:8734 --bundle cell   # a running one

Without ``--url`` it renders the cell's bundle (with its calibration sets) into a temporary folder,
starts ``binpick serve`` on it on 127.0.0.1 and stops it at the end. With ``--url`` the server must have
been started on ``--bundle``, the bundle whose rig and bin the loop renders.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from binpick.client import PickClient


def clear_bin(client: PickClient, scene, *, seed: int = 0, max_failures: int = 3, max_attempts: int = 30,
              spp: int | None = None) -> dict:
    """Pick from ``scene``'s pile through ``client`` until it is empty or ``max_failures`` picks in a row fail.

    Parameters
    ----------
    client : PickClient
        The service, started on a bundle of the same rig (cameras, lights, bin) as ``scene``.
    scene : Scene
        A simulated scene (``binpick sim``): its pile is the bin to clear, its first view the first image.
    seed : int
        Seeds each re-rendering and each execution.
    max_failures, max_attempts : int
        Stop after this many failures in a row, or attempts in all.
    spp : int, optional
        Samples per pixel of the re-renderings (default: the scene's rig's).

    Returns
    -------
    dict
        ``parts`` (at the start), ``picked``, ``attempts``, and ``log``: one dict per attempt with the
        pick ``id``, ``ok``, ``lifted``, ``part`` and ``reason``.
    """
    from binpick.sim import RigSettings, execute, pile_from_scene, remove_part, render_pile

    settings = RigSettings.from_dict({**scene.meta["rig"], **({"spp": spp} if spp else {})})
    pile = pile_from_scene(scene)
    view, log, failures, picked = scene, [], 0, 0
    n0 = len(pile.parts)
    for k in range(max_attempts):
        if not pile.parts or failures >= max_failures:
            break
        answer = client.pick(view)
        row = {"id": answer["id"], "ok": answer["ok"], "lifted": False, "part": 0, "reason": answer["reason"]}
        if answer["ok"]:
            outcome = execute(pile, answer["grasp"], seed=seed + k)
            row.update(lifted=bool(outcome.lifted), part=int(outcome.target_id), reason=outcome.reason)
            if outcome.lifted:
                pile = remove_part(pile, outcome.target_id, outcome=outcome)
        picked += row["lifted"]
        failures = 0 if row["lifted"] else failures + 1
        log.append(row)
        if pile.parts:
            view = render_pile(pile, settings, seed=seed + k + 1, calibration=False, interreflection=False)
    return {"parts": n0, "picked": picked, "attempts": len(log), "log": log}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--url", help="a running 'binpick serve' (default: start one here)")
    p.add_argument("--bundle", type=Path, help="with --url: the bundle that server was started on")
    p.add_argument("--objects", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--spp", type=int, default=8)
    args = p.parse_args(argv)

    import binpick as bp

    if args.url:
        if args.bundle is None:
            p.error("--url needs --bundle, the bundle the server was started on")
        scene = bp.io.load_bundle(args.bundle)
        with PickClient(args.url) as client:
            out = clear_bin(client, scene, seed=args.seed)
    else:
        from binpick.bench.serve import free_port, start_server, stop_server

        with tempfile.TemporaryDirectory(prefix="binpick-cell-") as tmp:
            print(f"rendering a bin of {args.objects} parts at {args.width}x{args.height} ...", file=sys.stderr)
            scene = bp.sim.make_scene(args.seed, args.objects, width=args.width, height=args.height, spp=args.spp)
            bundle = bp.io.save_bundle(scene, Path(tmp) / "cell")
            port = free_port()
            print("starting binpick serve (calibration, warm-up) ...", file=sys.stderr)
            server = start_server(bundle, port=port)
            try:
                with PickClient(f"http://127.0.0.1:{port}") as client:
                    out = clear_bin(client, scene, seed=args.seed)
            finally:
                stop_server(server)
    for row in out["log"]:
        what = f"lifted part {row['part']}" if row["lifted"] else f"failed: {row['reason']}"
        print(f"pick {row['id']}: {what}")
    print(f"cleared {out['picked']} of {out['parts']} parts in {out['attempts']} attempts")
    return 0 if out["picked"] == out["parts"] else 1


if __name__ == "__main__":
    sys.exit(main())
