import numpy as np
import pytest

import binpick as bp
from binpick.errors import InputError


@pytest.fixture(scope="module")
def pile():
    return bp.sim.make_pile(10, "torus", seed=5)


def test_parts_come_to_rest_inside_the_bin(pile):
    assert pile.settle.settled
    assert pile.settle.max_speed < 2.0 and pile.settle.max_angular_speed < 5.0
    centres = np.array([p.pose.translation for p in pile.parts])
    assert np.all(pile.bin.contains(centres))
    r = pile.models[0].params["minor_radius"]
    assert np.all(centres[:, 2] >= r - 1.0)  # nothing sank into the floor


def test_no_interpenetration_beyond_1mm(pile):
    assert pile.settle.max_penetration < 1.0


def test_same_seed_same_poses(pile):
    again = bp.sim.make_pile(10, "torus", seed=5)
    for a, b in zip(pile.parts, again.parts, strict=True):
        np.testing.assert_array_equal(a.pose.matrix(), b.pose.matrix())
    other = bp.sim.make_pile(10, "torus", seed=6)
    assert not np.allclose(other.parts[0].pose.translation, pile.parts[0].pose.translation)


def test_mixed_catalogue():
    p = bp.sim.make_pile(6, ["torus", "cylinder", "box"], seed=1)
    assert sorted({q.model for q in p.parts}) == [0, 1, 2]
    assert p.settle.settled and p.settle.max_penetration < 1.0


def test_bad_pile_arguments():
    with pytest.raises(InputError, match="n_objects"):
        bp.sim.make_pile(0)
    with pytest.raises(InputError, match="spread"):
        bp.sim.make_pile(3, spread=0)
