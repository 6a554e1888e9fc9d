"""Shared fixtures: small simulated scenes, rendered once per test session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.fixture(scope="session", autouse=True)
def _private_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    # tests never read or fill the user's cache
    os.environ.setdefault("BINPICK_CACHE", str(tmp_path_factory.mktemp("binpick-cache")))


@pytest.fixture(scope="session")
def small_scene():
    """Three tori at 160 × 120, noise off: fast enough to share across tests."""
    import binpick as bp

    return bp.sim.make_scene(seed=3, n_objects=3, width=160, height=120, spp=16, noise=False)


@pytest.fixture(scope="session")
def lone_torus_scene():
    """One torus at 320 × 240 (its tube must span several pixels), noise off, for radiometry."""
    import binpick as bp

    return bp.sim.make_scene(seed=1, n_objects=1, width=320, height=240, spp=16, noise=False)


@pytest.fixture(scope="session")
def lone_torus_640():
    """One torus at the default 640 × 480 (few samples per pixel), for the whole pipeline."""
    import binpick as bp

    return bp.sim.make_scene(seed=1, n_objects=1, width=640, height=480, spp=4, noise=False)


@pytest.fixture(scope="session")
def served_bundle(tmp_path_factory):
    """Three tori at 200 × 150 as a bundle with its tables where ``binpick calibrate`` writes them: what
    the pick service's tests load (tests/test_service*.py, tests/test_fuzz_requests.py). Larger than
    ``small_scene``: at 160 × 120 the pipeline finds a collision-free grasp only by luck, and the
    service's tests need one. At 200 × 150 it is still a matter of the pile: of seeds 5-13 the
    semi-global matcher's pipeline picks in 9, 11, 12 and 13, the rounds matcher's in 5, 9, 11, 12 and 13;
    seed 12 picks with both."""
    import binpick as bp
    from binpick.pipeline import calibrate_photometric, calibrate_stereo, table_paths

    scene = bp.sim.make_scene(seed=12, n_objects=3, width=200, height=150, spp=16, noise=False)
    path = bp.io.save_bundle(scene, tmp_path_factory.mktemp("served") / "cell")
    pp, sp = table_paths(path)
    pp.parent.mkdir()
    calibrate_photometric(scene).save(pp)
    calibrate_stereo(scene).save(sp)
    return path
