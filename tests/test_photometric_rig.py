"""The simulator's photometric rig: presets, near lamps, sensor response; how rig settings reach the CLI."""

from __future__ import annotations

import numpy as np
import pytest

from binpick.cli.evaluate import rig_options
from binpick.cli.sim import rig_settings
from binpick.errors import InputError
from binpick.sim import RigSettings
from binpick.sim.rig import light_positions, resolve_preset, sphere_centres, vignette
from binpick.sim.sensor import expose


def test_ideal_preset_is_left_as_it_is() -> None:
    s = RigSettings()
    assert resolve_preset(s, 3) is s
    assert s.lights == "distant" and s.vignetting == 0 and s.response_gamma == 1 and len(sphere_centres(s)) == 1


def test_realistic_preset_draws_within_the_issue_bounds() -> None:
    draws = [resolve_preset(RigSettings(preset="realistic"), seed) for seed in range(8)]
    for r in draws:
        assert r.lights == "near" and r.preset_seed is not None
        assert all(500 <= d <= 2000 for d in r.light_distances)
        assert 0.9 <= r.calibration_exposure <= 1.1 and 0.85 <= r.sphere_albedo_ratio <= 1.15
        assert 0.1 <= r.vignetting <= 0.3 and 1.0 <= r.response_gamma <= 2.2 and r.bits in (8, 12)
        assert len(sphere_centres(r)) == 3
        # the spheres stay on the floor, away from where the walls' shadows fall
        assert np.all(np.abs(sphere_centres(r)[:, :2]) < 120) and np.allclose(sphere_centres(r)[:, 2], 40.0)
        np.testing.assert_allclose(np.linalg.norm(light_positions(r), axis=1), r.light_distances)
    assert len({r.light_distances for r in draws}) == len(draws)  # seeded, not constant


def test_realistic_preset_is_seeded_and_idempotent() -> None:
    a = resolve_preset(RigSettings(preset="realistic"), 5)
    assert a == resolve_preset(RigSettings(preset="realistic"), 5)
    assert resolve_preset(a, 99) == a  # drawn again from its own seed
    assert RigSettings.from_dict(a.to_dict()) == a


@pytest.mark.parametrize(
    "bad", [{"lights": "far"}, {"preset": "bogus"}, {"vignetting": 1.5}, {"light_distances": (10.0, 900.0, 900.0)},
            {"response_gamma": 0.0}, {"sphere_xy": (1.0, 2.0, 3.0)}, {"calibration_exposure": -1.0}],
)
def test_bad_rig_settings(bad: dict) -> None:
    with pytest.raises(InputError):
        RigSettings(**bad)


def test_vignetting_and_response() -> None:
    s = RigSettings(width=64, height=48, vignetting=0.2)
    v = vignette(s)
    assert v.max() <= 1.0 and v[0, 0] == pytest.approx(0.8) and v[24, 32] > 0.999
    radiance = np.full((4, 4), 0.25)
    linear = expose(radiance, white=1.0, bits=12, full_well=2e4, read_noise=0, rng=None)
    curved = expose(radiance, white=1.0, bits=12, full_well=2e4, read_noise=0, rng=None, response_gamma=2.0)
    top = 4095
    assert linear[0, 0] == round(0.9 * top * 0.25) and curved[0, 0] == round(0.9 * top * 0.5)


def test_rig_settings_from_the_command_line() -> None:
    got = rig_settings(["preset=realistic", "rig.light_distances=800,900,1000", "vignetting=0.2", "noise=false"])
    assert got == {"preset": "realistic", "light_distances": (800.0, 900.0, 1000.0), "vignetting": 0.2,
                   "noise": False}
    assert rig_options(["segment.max_targets=1", "rig.preset=realistic"]) == {"preset": "realistic"}
    for bad in (["nofield=1"], ["preset"], ["vignetting=much"], ["lights=far"]):
        with pytest.raises(InputError):
            rig_settings(bad)


def test_realistic_scene_records_its_rig_and_calibrates_near_lights(tmp_path) -> None:
    from binpick.io import load_bundle, save_bundle
    from binpick.pipeline import calibrate_photometric
    from binpick.sim import make_scene

    scene = make_scene(0, 2, width=160, height=120, spp=2, preset="realistic", interreflection=False)
    rig = scene.meta["rig"]
    assert rig["preset"] == "realistic" and rig["lights"] == "near" and rig["preset_seed"] == 0
    assert all(light["kind"] == "near" and len(light["position"]) == 3 for light in scene.lights)
    cal = scene.calibration["photometric"]
    assert len(cal["centers"]) == 3 and cal["response"]["gamma"] == rig["response_gamma"]
    assert scene.images["photometric/0"].dtype == (np.uint8 if rig["bits"] == 8 else np.uint16)
    back = load_bundle(save_bundle(scene, tmp_path / "b"))
    assert back.meta["rig"] == rig
    table = calibrate_photometric(back)
    near = table.provenance["near_lights"]
    assert len(table.provenance["spheres"]) == 3 and table.response_gamma == rig["response_gamma"]
    true = np.array([light["position"] for light in scene.lights])
    # at 160 x 120 and 2 samples a pixel the lamps come within a fifth of their distance
    assert np.all(np.linalg.norm(np.asarray(near["positions"]) - true, axis=1) < 0.2 * np.linalg.norm(true, axis=1))
