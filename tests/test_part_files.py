"""Part files: length units, STEP, refusal of meshes that are not solids, symmetry found from the mesh."""

import importlib.util
import warnings

import numpy as np
import pytest
import trimesh

import binpick as bp
from binpick.errors import InputError, MeshError
from binpick.geometry import axis_angle, random_rotation
from binpick.objects.symmetry_search import find_symmetry
from binpick.objects.units import UnitsWarning, likely_unit


def test_units_scale_and_the_warning_names_the_likely_unit(tmp_path):
    p = tmp_path / "block.stl"
    trimesh.creation.box((0.034, 0.025, 0.034)).export(p)  # an angle block exported in metres
    with pytest.warns(UnitsWarning, match="likely in m: pass --units m"):
        part = bp.objects.get(str(p))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        part = bp.objects.get(str(p), units="m")
    np.testing.assert_allclose(np.ptp(part.mesh.vertices, axis=0), [34, 25, 34], atol=1e-3)
    again = bp.objects.from_spec(part.spec())  # the bundle's spec keeps the unit
    assert part.spec()["units"] == "m" and again.mesh_hash == part.mesh_hash
    assert likely_unit(1.34) == "inch" and likely_unit(0.0001) is None
    with pytest.raises(InputError, match="unknown length unit 'ft'"):
        bp.objects.get(str(p), units="ft")


def test_inches_are_read_as_inches(tmp_path):
    p = tmp_path / "plate.stl"
    trimesh.creation.box((2.7, 2.95, 0.63)).export(p)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        part = bp.objects.from_file(p, units="inch")
    np.testing.assert_allclose(np.ptp(part.mesh.vertices, axis=0), [68.58, 74.93, 16.002], atol=1e-3)


def test_self_intersecting_mesh_is_refused_naming_the_problem(tmp_path):
    a, b = trimesh.creation.box((20, 20, 20)), trimesh.creation.box((20, 20, 20))
    b.apply_translation((7, 6, 5))
    p = tmp_path / "two_boxes.stl"
    trimesh.util.concatenate([a, b]).export(p)  # watertight, consistent, but two bodies through each other
    with pytest.raises(MeshError, match=r"intersects itself: \d+ pairs of triangles cross"):
        bp.objects.from_file(p)


def test_mesh_with_holes_is_refused_naming_the_holes(tmp_path):
    m = trimesh.creation.cylinder(10, 20, sections=16)
    m.update_faces(np.arange(len(m.faces)) % 7 != 0)
    p = tmp_path / "holed.stl"
    m.export(p)
    with pytest.raises(MeshError, match=r"not watertight: \d+ open edges \(holes\)"):
        bp.objects.from_file(p)


@pytest.mark.skipif(importlib.util.find_spec("build123d") is None, reason="build123d (binpick[cad]) not installed")
def test_step_file_loads(tmp_path):
    import build123d as bd

    p = tmp_path / "plate.step"
    bd.export_step(bd.Box(30, 20, 8) - bd.Cylinder(4, 8), str(p))
    part = bp.objects.get(str(p))
    assert part.mesh.is_watertight
    assert np.isclose(part.mesh.volume, 30 * 20 * 8 - np.pi * 16 * 8, rtol=0.01)


def test_step_without_build123d_says_export_stl(tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_cad(name, *args, **kwargs):
        if name == "build123d":
            raise ImportError(name)
        return real(name, *args, **kwargs)

    p = tmp_path / "part.stp"
    p.write_text("ISO-10303-21;")
    monkeypatch.setattr(builtins, "__import__", no_cad)
    with pytest.raises(MeshError, match=r"export the part .* as STL"):
        bp.objects.from_file(p)


def _centred(m: trimesh.Trimesh) -> trimesh.Trimesh:
    m = m.copy()
    m.apply_translation(-m.center_mass)
    return m


def _hex_nut() -> trimesh.Trimesh:
    body = trimesh.creation.cylinder(15, 12, sections=6)
    return trimesh.boolean.difference([body, trimesh.creation.cylinder(8, 20, sections=48)], engine="manifold")


def test_symmetry_groups_of_a_box_a_hex_nut_and_a_cylinder():
    rng = np.random.default_rng(3)
    turn = random_rotation(rng)  # the part's frame need not be its axes'
    box = trimesh.creation.box((50, 30, 20))
    box.apply_transform(np.block([[turn, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]))
    s = find_symmetry(_centred(box), n_samples=1500, cache=False)
    assert s.axis is None and len(s.group) == 4  # the three half turns about its axes
    for g in s.group:
        assert np.allclose(g, turn @ np.diag(np.round(np.diag(turn.T @ g @ turn))) @ turn.T, atol=1e-3)

    s = find_symmetry(_centred(_hex_nut()), n_samples=1500, cache=False)
    assert s.axis is None and len(s.group) == 12  # dihedral D6: six turns, six flips
    angles = sorted(round(np.degrees(bp.geometry.rotation_angle(g))) for g in s.group)
    assert angles == [0, 60, 60, 120, 120, 180, 180, 180, 180, 180, 180, 180]

    s = find_symmetry(_centred(trimesh.creation.cylinder(15, 40, sections=64)), n_samples=1500, cache=False)
    assert s.axis is not None and abs(abs(s.axis[2]) - 1) < 1e-6 and len(s.group) == 2
    r = random_rotation(rng)
    assert s.attitude_error(r, r @ axis_angle((0, 0, 1), 0.7)) < 1e-6  # free spin about the axis
    assert s.attitude_error(r, r @ axis_angle((1, 0, 0), np.pi)) < 1e-6  # end for end
    assert np.isclose(s.attitude_error(r, r @ axis_angle((1, 0, 0), 0.4)), 0.4)


def test_a_mesh_part_compares_attitudes_modulo_its_found_symmetry(tmp_path):
    p = tmp_path / "block.stl"
    trimesh.creation.box((40, 40, 20)).export(p)  # square: four quarter turns about z, four flips
    part = bp.objects.from_file(p)
    assert len(part.symmetry.group) == 8
    r = random_rotation(np.random.default_rng(0))
    assert part.symmetry.attitude_error(r, r @ axis_angle((0, 0, 1), np.pi / 2)) < 1e-3
    assert part.symmetry.attitude_error(r, r @ axis_angle((1, 1, 0), np.pi)) < 1e-3
    assert np.isclose(part.symmetry.attitude_error(r, r @ axis_angle((0, 0, 1), 0.3)), 0.3, atol=1e-3)
