"""The catalogue of machined parts built from code, and their cached legal grasps."""

import numpy as np
import pytest

import binpick as bp
from binpick.errors import InputError
from binpick.objects.legal_grasps import legal_grasps

# rotation group found from each mesh: order of the finite group, or "axis" (+ whether it has the flip)
EXPECTED = {"bracket": 1, "nut": 12, "bushing": ("axis", False), "tee": 2, "gear": ("axis", False),
            "shaft": ("axis", False)}


@pytest.mark.parametrize("name", list(EXPECTED))
def test_catalogue_parts_are_solids_with_their_symmetry(name):
    part = bp.objects.get(name)
    assert part.mesh.is_watertight and part.mesh.volume > 0
    bp.objects.check_mesh(part.mesh)  # no holes, no self-intersections
    np.testing.assert_allclose(part.mesh.center_mass, 0, atol=1e-6)
    assert min(part.mesh.extents) + 8 <= bp.grasp.Gripper().max_opening  # the default gripper can hold it
    want = EXPECTED[name]
    if isinstance(want, tuple):
        assert part.symmetry.axis is not None and (len(part.symmetry.group) > 1) == want[1]
    else:
        assert part.symmetry.axis is None and len(part.symmetry.group) == want
    assert part.spec() == {"kind": "catalogue", "name": name}
    assert bp.objects.from_spec(part.spec()) is part
    # the physics pieces cover the part
    lo = np.min([g.vertices.min(0) for g in part.collision], axis=0)
    hi = np.max([g.vertices.max(0) for g in part.collision], axis=0)
    np.testing.assert_allclose(lo, part.mesh.bounds[0], atol=1.0)
    np.testing.assert_allclose(hi, part.mesh.bounds[1], atol=1.0)


def test_aliases_and_unknown_names():
    assert bp.objects.get("hex_nut") is bp.objects.get("nut")
    with pytest.raises(InputError, match=r"unknown part model 'sprocket'.*bracket, nut"):
        bp.objects.get("sprocket")


def test_legal_grasps_fit_the_gripper_and_are_cached():
    nut = bp.objects.get("nut")
    g = bp.grasp.Gripper()
    c = legal_grasps(nut, g)
    assert len(c) > 100
    assert np.all(g.fits(c.opening))
    assert not bp.grasp.configurations.fingers_enter_part(nut.mesh, c.subset(np.arange(0, len(c), 50)), g).any()
    widths = set(np.round(c.opening).astype(int).tolist())
    assert 12 in widths  # across the faces (12 mm thick)
    again = legal_grasps(nut, g)
    assert again is c and not c.position.flags.writeable  # kept in memory, shared read-only
    fresh = legal_grasps(nut, g, cache=False)
    np.testing.assert_array_equal(fresh.position, c.position)
    narrow = legal_grasps(nut, bp.grasp.Gripper(max_opening=16.0))
    assert narrow.opening.max() + 8 <= 16.0 and len(narrow) < len(c)
