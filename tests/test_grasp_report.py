"""Figures of grasp planning render (Figs. 20, 21, 26, 27)."""

from __future__ import annotations

import io

import pytest

import binpick as bp
from _synthetic_piles import fig19_scene, fig23_scene
from binpick.errors import InputError
from binpick.report.grasp import clearance_map, clearance_profile, footprints_on_elevation

TORUS = bp.objects.torus()


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def test_figures_render():
    e, pose = fig19_scene()
    p2 = bp.grasp.plan(None, None, e, TORUS, strategy="ring2d", pose=pose)
    assert _png(clearance_profile(p2)).startswith(b"\x89PNG")
    assert _png(footprints_on_elevation(p2, e)).startswith(b"\x89PNG")
    e3, pose3 = fig23_scene()
    p3 = bp.grasp.plan(None, None, e3, TORUS, strategy="ring3d", pose=pose3)
    assert _png(clearance_map(p3)).startswith(b"\x89PNG")
    failed = bp.grasp.plan(None, None, e3, TORUS, strategy="ring2d", pose=pose3)
    assert _png(footprints_on_elevation(failed, e3)).startswith(b"\x89PNG")
    box = bp.objects.box()
    anti = bp.grasp.plan(None, None, e, box, strategy="antipodal", pose=pose)
    with pytest.raises(InputError):
        clearance_map(anti)
