"""What an evaluation ran on: package versions, Python, the CPU and binpick's commit.

A pile is a chaotic system: a pick that moves a part by a hundredth of a millimetre more or less leaves
another pile for the next one, so a bin clearing's attempts on another CPU or with other releases of
MuJoCo, Mitsuba, OpenCV or numba part ways after a few picks (the same bin cleared with the same matcher
on two machines: its sixth attempt planned a grasp of 4.8 mm finger clearance that closed on nothing on
one, one of 7.8 mm that lifted its part on the other). Each run records where it ran beside its results,
so that figures are compared only where they can agree.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

__all__ = ["ENVIRONMENT_FILE", "PACKAGES", "environment", "record_environment"]

ENVIRONMENT_FILE = "environment.jsonl"
PACKAGES = (
    "binpick", "numpy", "scipy", "opencv-python-headless", "mujoco", "mitsuba", "drjit", "numba", "llvmlite",
    "trimesh", "scikit-image", "dask", "distributed",
)
"""The distributions whose versions can change an evaluation's figures."""


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _commit() -> str:
    """binpick's git commit (``+dirty`` with uncommitted changes), or ``""`` outside a checkout."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short=12", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=here, capture_output=True, text=True,
            timeout=10, check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return head + ("+dirty" if dirty else "")


def environment() -> dict:
    """This process's environment: ``python``, ``platform``, ``cpu``, ``cores``, ``commit`` and ``packages``
    (``{name: version}`` of :data:`PACKAGES`, ``None`` where not installed)."""
    packages: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            packages[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            packages[name] = None
    return {
        "python": sys.version.split()[0], "platform": platform.platform(), "cpu": _cpu(), "cores": os.cpu_count(),
        "commit": _commit(), "packages": packages,
    }


def record_environment(outdir: Path, workers: list[dict]) -> str | None:
    """Append this run's environment to ``outdir/environment.jsonl``: the client's and each distinct one of
    its ``workers`` (as :func:`environment` gives them, run on each worker).

    Returns
    -------
    str or None
        A one-line note when an earlier run of the folder ran elsewhere (other packages, CPU or commit):
        its rows and this run's may not agree as one run's would.
    """
    path = Path(outdir) / ENVIRONMENT_FILE
    here = environment()
    distinct = [w for k, w in enumerate(workers) if w not in workers[:k]]
    earlier = [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []
    note = None
    if earlier and _what_counts(earlier[-1]["workers"]) != _what_counts(distinct):
        note = (
            f"note: {outdir} was started with other packages, another CPU or commit ({path} lists both); "
            "its piles may differ from those of one uninterrupted run"
        )
    entry = {"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "client": here, "workers": distinct}
    with open(path, "a") as fh:
        fh.write(json.dumps(entry, sort_keys=True) + "\n")
    return note


def _what_counts(environments: list[dict]) -> set[str]:
    """What of each environment can change the figures (packages, CPU, commit), comparable as a set."""
    return {json.dumps([e["packages"], e["cpu"], e["commit"]], sort_keys=True) for e in environments}
