"""The OpenCV mask morphology against scipy.ndimage's, on random masks."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from binpick.segment.morphology import dilated, filled_holes


@st.composite
def masks(draw: st.DrawFn) -> np.ndarray:
    h, w = draw(st.integers(1, 40)), draw(st.integers(1, 40))
    density = draw(st.floats(0.0, 0.7))
    seed = draw(st.integers(0, 2**32 - 1))
    return np.random.default_rng(seed).random((h, w)) < density


@settings(max_examples=150, deadline=None)
@given(masks(), st.integers(0, 9))
def test_dilated_is_scipys_binary_dilation(mask: np.ndarray, steps: int) -> None:
    want = ndimage.binary_dilation(mask, iterations=steps) if steps > 0 else mask
    got = dilated(mask, steps)
    assert got.dtype == bool and got.shape == mask.shape
    assert np.array_equal(got, want)


@settings(max_examples=150, deadline=None)
@given(masks())
def test_filled_holes_is_scipys_binary_fill_holes(mask: np.ndarray) -> None:
    assert np.array_equal(filled_holes(mask), ndimage.binary_fill_holes(mask))


def test_a_ring_is_filled_and_grown_as_a_diamond() -> None:
    ring = np.zeros((9, 9), bool)
    ring[2:7, 2:7] = True
    ring[4, 4] = False
    assert filled_holes(ring)[4, 4] and not ring[4, 4]
    dot = np.zeros((7, 7), bool)
    dot[3, 3] = True
    grown = dilated(dot, 2)
    assert grown.sum() == 13  # the city-block ball of radius 2
    assert grown[3, 1] and grown[1, 3] and not grown[1, 1]
