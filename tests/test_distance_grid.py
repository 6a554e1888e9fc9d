"""A part's distance grid: the surface fit's nearest-point queries."""

import numpy as np
import pytest
import trimesh

import binpick as bp
from binpick.objects._grid_kernels import grid_query, grid_query_numpy
from binpick.objects.distance_grid import distance_grid


@pytest.fixture(scope="module")
def bracket():
    return bp.objects.get("bracket")


def test_distance_and_nearest_point_agree_with_trimesh(bracket):
    grid = distance_grid(bracket)
    rng = np.random.default_rng(1)
    on, _ = trimesh.sample.sample_surface(bracket.mesh, 2000, seed=rng)
    q = on + rng.normal(0, 1.0, on.shape)  # stereo points about a fitted part
    closest, dist, _ = trimesh.proximity.closest_point(bracket.mesh, q)
    signed = np.where(bracket.mesh.contains(q), -dist, dist)
    d, n = grid.query(q)
    err = np.abs(d - signed)
    # exact beside a face; off by a fraction of the 1 mm voxel beside an edge
    assert np.median(err) < 0.01
    assert np.percentile(err, 99) < 0.6
    foot = q - d[:, None] * n
    assert np.median(np.linalg.norm(foot - closest, axis=1)) < 0.01
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)


def test_points_off_the_grid_have_no_distance(bracket):
    grid = distance_grid(bracket)
    d, n = grid.query(np.array([[0.0, 0.0, 500.0], [0.0, 0.0, 0.0]]))
    assert np.isnan(d[0]) and not n[0].any()
    assert np.isfinite(d[1])


def test_kernel_agrees_with_numpy_reference(bracket):
    g = distance_grid(bracket)
    rng = np.random.default_rng(0)
    hi = g.origin + np.array(g.distance.shape) * g.spacing
    p = rng.uniform(g.origin - 5, hi + 5, (5000, 3))  # some off the grid
    fast = grid_query(g.origin, g.spacing, g.distance, g.direction, p)
    ref = grid_query_numpy(g.origin, g.spacing, g.distance, g.direction, p)
    assert np.array_equal(np.isnan(fast[0]), np.isnan(ref[0])) and np.isnan(ref[0]).any()
    np.testing.assert_allclose(fast[0], ref[0], atol=1e-9)
    np.testing.assert_array_equal(fast[1], ref[1])


def test_grid_is_kept_on_disk_and_read_back_the_same(bracket):
    from binpick._cache import cache_dir
    from binpick.objects import distance_grid as module

    built = distance_grid(bracket)
    files = list(cache_dir("grids").glob(f"{bracket.mesh_hash}_1_15_v*.npz"))
    assert len(files) == 1
    module._grid.cache_clear()  # as a new process would
    read = distance_grid(bracket)
    assert read is not built
    for a, b in ((read.distance, built.distance), (read.direction, built.direction), (read.origin, built.origin)):
        np.testing.assert_array_equal(a, b)
    assert read.spacing == built.spacing
    # a damaged file is built again and rewritten
    files[0].write_bytes(b"not a grid")
    module._grid.cache_clear()
    again = distance_grid(bracket)
    np.testing.assert_array_equal(again.distance, built.distance)
    module._grid.cache_clear()
    np.testing.assert_array_equal(distance_grid(bracket).direction, built.direction)


def test_grid_without_the_disk_cache_writes_nothing(bracket):
    from binpick._cache import cache_dir

    grid = distance_grid(bracket, margin=12.0, cache=False)
    assert np.isfinite(grid.distance).all()
    assert not list(cache_dir("grids").glob(f"{bracket.mesh_hash}_1_12_v*.npz"))
