"""The compiled lookup agrees with its plain numpy reference (STYLE.md rule 4)."""

from __future__ import annotations

import numpy as np
import pytest

import _synthetic_photometric as syn
import binpick.photometric as pm
from binpick.photometric._kernels import lookup_numba, lookup_numpy


def _same(a: tuple, b: tuple) -> None:
    for x, y in zip(a, b, strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, rtol=1e-6, equal_nan=True)
        else:
            assert np.array_equal(x, y)


@pytest.mark.parametrize("albedo_free", [False, True])
@pytest.mark.parametrize("with_mask", [False, True])
def test_numba_matches_numpy_on_random_input(albedo_free: bool, with_mask: bool) -> None:
    rng = np.random.default_rng(7)
    c = 2 if albedo_free else 3
    bins = np.array([13, 11, 7][:c], dtype=np.int64)
    cells = int(np.prod(bins))
    p = 50
    index = np.where(rng.uniform(size=cells) < 0.3, -1, rng.integers(0, p, cells)).astype(np.int32)
    normals = rng.normal(size=(p, 3)).astype(np.float32)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    reciprocal = rng.uniform(0.5, 2, p).astype(np.float32)  # of the calibration brightness
    images = rng.uniform(-0.1, 1.2, (3, 61, 71)).astype(np.float32)  # more pixels than a block
    images[:, 0, :5] = np.float32(1.0)  # on the saturation level exactly
    images[:, 1, :5] = np.float32(0.05)  # on the dark level exactly
    lo = np.full(c, 0.05 if not albedo_free else 0.1)
    inv_step = bins / (1.0 - lo) if not albedo_free else bins / 0.5
    mask = rng.uniform(size=(61, 71)) < 0.8 if with_mask else np.zeros((0, 0), bool)
    cells = np.concatenate([normals, reciprocal[:, None]], 1)
    args = (images, mask, index, cells, lo, inv_step, bins,
            np.full(3, 0.05, np.float32), np.full(3, 1.0, np.float32), albedo_free)
    ref, fast = lookup_numpy(*args), lookup_numba(*args)
    _same(ref, fast)
    reasons = set(np.unique(ref[3]).tolist())
    assert {0, 2, 3, 4} <= reasons and ((1 in reasons) == with_mask)


@pytest.mark.parametrize("mode", ["brightness", "albedo_free"])
def test_numba_matches_numpy_on_a_real_table(mode: str) -> None:
    table = pm.calibrate_sphere(syn.sphere(noise=0.003, seed=1).images, mode=mode, bins=40)
    images = syn.torus_on_floor(noise=0.003, seed=3).images
    args = (images, np.zeros((0, 0), bool), table.index.reshape(-1), table._cells, table._lo32, table._inv_step32,
            np.asarray(table.index.shape, dtype=np.int64), table.dark, table.saturation, mode == "albedo_free")
    _same(lookup_numpy(*args), lookup_numba(*args))
