"""``binpick serve BUNDLE``: the pipeline as an HTTP service (docs/service.md)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from binpick.cli._options import add_config_arguments, config_from_args

EPILOG = """examples:
  binpick serve scene0                          http://127.0.0.1:8734, docs at /docs
  binpick serve --bundle cell --workers 2 --queue 4
  BINPICK_TOKEN=s3cret binpick serve cell --host 0.0.0.0   other machines send 'Authorization: Bearer s3cret'
  curl -F photometric_0=@p0.png -F photometric_1=@p1.png -F photometric_2=@p2.png \\
       -F stereo_left=@l.png -F stereo_right=@r.png http://127.0.0.1:8734/pick
"""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve",
        help="serve picks over HTTP to a robot cell (POST /pick, /health, /metrics, /docs)",
        description="Load a bundle's cameras and calibration tables once, compile the kernels, and answer pick "
        "requests over HTTP: POST /pick with the five images (PNG/TIFF or one .npz) gives the pick as "
        "result.json has it, with an id; GET /picks/ID/report its HTML report; GET /health; GET /metrics "
        "(Prometheus). Binds 127.0.0.1 unless told; any other address needs a token.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("bundle", type=Path, nargs="?", help="the cell's bundle (cameras, calibration sets or tables/)")
    p.add_argument("--bundle", dest="bundle_opt", type=Path, metavar="BUNDLE", help="the same, as an option")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: 127.0.0.1, this machine only)")
    p.add_argument("--port", type=int, default=8734, help="TCP port (default: 8734)")
    p.add_argument("--workers", type=int, default=1, help="picks run at once, one pipeline each (default: 1)")
    p.add_argument("--queue", type=int, default=8, help="picks waiting for a worker before 429 (default: 8)")
    p.add_argument("--token", help="require this bearer token (default: $BINPICK_TOKEN; needed off loopback)")
    p.add_argument("--keep", type=int, default=16, help="picks kept in memory for their reports (default: 16)")
    p.add_argument("--data", type=Path, help="also write every answer to DATA/picks/ID.json")
    p.add_argument("--max-request-mb", type=float, default=64.0, help="largest request body (default: 64)")
    p.add_argument("--no-warm", action="store_true", help="skip the warm-up run (the first pick compiles)")
    add_config_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from binpick.errors import InputError
    from binpick.service import PickPipeline, ServiceSettings, serve
    from binpick.service.server import check_address, token_for

    bundle = args.bundle_opt or args.bundle
    if bundle is None:
        raise InputError("give the cell's bundle: binpick serve BUNDLE (or --bundle BUNDLE)")
    if args.workers < 1 or args.queue < 0 or args.keep < 0 or not 0 < args.max_request_mb:
        raise InputError("--workers must be >= 1, --queue and --keep >= 0, --max-request-mb > 0")
    if not 0 <= args.port <= 65535:
        raise InputError(f"--port {args.port} is not a TCP port (0-65535)")
    token = token_for(args.host, args.token)
    check_address(args.host, args.port)
    cfg = config_from_args(args)
    t0 = time.perf_counter()
    pipeline = PickPipeline.from_bundle(bundle, cfg)
    print(f"binpick serve: loaded {bundle} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr, flush=True)
    if not args.no_warm:
        warm = pipeline.warm()
        print(f"binpick serve: warmed the pipeline ({warm:.1f} s)", file=sys.stderr, flush=True)
    settings = ServiceSettings(workers=args.workers, queue_size=args.queue, token=token, keep=args.keep,
                               data_dir=args.data, max_request_mb=args.max_request_mb)
    print(f"binpick serve: http://{args.host}:{args.port} (docs at /docs){', token required' if token else ''}",
          file=sys.stderr, flush=True)
    serve(pipeline, settings, host=args.host, port=args.port)
    return 0
