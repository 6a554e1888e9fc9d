"""Malformed pick requests (issue 34): every one is a specific 4xx with a one-line reason, never a 500.

Hypothesis builds requests that are wrong in one way each -- a field missing, doubled, unknown or text,
an image truncated, garbled, of the wrong size, bit depth or pixel format, an ``.npz`` with wrong,
missing or mis-typed arrays or a header claiming a huge array, a wrong content type, frame or format --
and sends them to the app. The pipeline is never reached: it is replaced by one that fails the test.
"""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from binpick.client import encode_npz, encode_png
from binpick.service import PickPipeline, ServiceSettings, create_app
from binpick.service.payload import PICK_ROLES

FUZZ = settings(max_examples=40, derandomize=True, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
FIELDS = [r.replace("/", "_") for r in PICK_ROLES]


@pytest.fixture(scope="module")
def app_client(served_bundle):
    pipeline = PickPipeline.from_bundle(served_bundle)

    def never(_images):
        raise AssertionError("a malformed request reached the pipeline")

    pipeline.pick = never  # any request that gets this far answers 500, which the tests refuse
    app = create_app(pipeline, ServiceSettings(max_request_mb=4))
    with TestClient(app, raise_server_exceptions=False) as c:
        c.images = {r: pipeline.scene.images[r] for r in PICK_ROLES}
        yield c


def _refused(r, *allowed: int) -> None:
    assert 400 <= r.status_code < 500, (r.status_code, r.text[:300])
    if allowed:
        assert r.status_code in allowed, (r.status_code, r.text[:300])
    body = r.json()
    assert body["status"] == r.status_code and body["error"] and "\n" not in body["error"]
    assert "Traceback" not in r.text


def _tiff(a: np.ndarray) -> bytes:
    import imageio.v3 as iio

    return bytes(iio.imwrite("<bytes>", a, extension=".tif"))


@st.composite
def bad_multipart(draw, images):
    files = {f: [(f"{f}.png", encode_png(images[r]), "image/png")] for f, r in zip(FIELDS, PICK_ROLES, strict=True)}
    field = draw(st.sampled_from(FIELDS))
    a = images[PICK_ROLES[FIELDS.index(field)]]
    defect = draw(st.sampled_from(
        ["missing", "extra", "bytes", "truncate", "size", "depth", "rgb16", "float", "text", "twice", "empty"]
    ))
    if defect == "missing":
        del files[field]
    elif defect == "extra":
        name = draw(st.text(min_size=1, max_size=10).filter(lambda s: s.strip().lower() not in ("npz", *FIELDS)))
        files[name] = [("x.png", encode_png(a), "image/png")]
    elif defect == "bytes":
        files[field] = [("x.png", draw(st.binary(min_size=1, max_size=200)), "image/png")]
    elif defect == "truncate":
        data = encode_png(a)
        files[field] = [("x.png", data[: int(draw(st.floats(0.0, 0.9)) * len(data))] or b"\x89", "image/png")]
    elif defect == "size":
        h, w = draw(st.tuples(st.integers(2, 200), st.integers(2, 200)).filter(lambda s: s != a.shape))
        files[field] = [("x.png", encode_png(np.zeros((h, w), a.dtype)), "image/png")]
    elif defect == "depth":
        other = np.uint8 if a.dtype == np.uint16 else np.uint16
        files[field] = [("x.png", encode_png(a.astype(other)), "image/png")]
    elif defect == "rgb16":
        files[field] = [("x.tif", _tiff(np.stack([a] * 3, -1)), "image/tiff")]
    elif defect == "float":
        files[field] = [("x.tif", _tiff(a.astype(np.float32)), "image/tiff")]
    elif defect == "text":
        return files, {field: "not a file"}
    elif defect == "twice":
        files[field] = files[field] * 2
    elif defect == "empty":
        files[field] = [("x.png", b"", "image/png")]
    return files, {}


def _post_form(client, files, data):
    flat = [(name, f) for name, fs in files.items() for f in fs]
    return client.post("/pick", files=flat, data=data)


@FUZZ
@given(data=st.data())
def test_a_malformed_form_is_a_specific_4xx(app_client, data):
    files, fields = data.draw(bad_multipart(app_client.images))
    _refused(_post_form(app_client, files, fields), 400, 415, 422)


def _npz(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


@st.composite
def bad_npz(draw, images):
    arrays = {f: images[r] for f, r in zip(FIELDS, PICK_ROLES, strict=True)}
    field = draw(st.sampled_from(FIELDS))
    a = arrays[field]
    defect = draw(st.sampled_from(["missing", "extra", "dtype", "shape", "truncate", "garbage", "object", "huge"]))
    if defect == "missing":
        del arrays[field]
    elif defect == "extra":
        arrays[draw(st.text("abcdefxyz_", min_size=1, max_size=8).filter(lambda s: s not in FIELDS))] = a
    elif defect == "dtype":
        dt = draw(st.sampled_from([np.float32, np.float64, np.int64, np.bool_, np.int8, np.complex64]))
        arrays[field] = a.astype(dt)
    elif defect == "shape":
        shape = draw(st.lists(st.integers(0, 50), min_size=0, max_size=4).filter(lambda s: tuple(s) != a.shape))
        arrays[field] = np.zeros(shape, a.dtype)
    elif defect == "truncate":
        body = _npz(arrays)
        return body[: int(draw(st.floats(0.0, 0.95)) * len(body))]
    elif defect == "garbage":
        return draw(st.binary(max_size=300))
    elif defect == "object":
        arrays[field] = np.array([{"a": 1}, None], dtype=object)
    elif defect == "huge":
        return _huge_member(arrays, field, draw(st.sampled_from([(10**6, 10**6), (2**40,), (120, 160, 10**9)])))
    return _npz(arrays)


def _huge_member(arrays: dict, field: str, shape: tuple) -> bytes:
    """An npz whose member ``field`` has a header claiming ``shape`` and a few bytes of data."""
    from numpy.lib import format as npy

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, a in arrays.items():
            if name == field:
                head = io.BytesIO()
                npy.write_array_header_1_0(head, {"descr": "<u2", "fortran_order": False, "shape": shape})
                zf.writestr(f"{name}.npy", npy.magic(1, 0) + head.getvalue()[8:] + b"\0" * 64)
            else:
                member = io.BytesIO()
                np.save(member, a)
                zf.writestr(f"{name}.npy", member.getvalue())
    return buf.getvalue()


@FUZZ
@given(data=st.data())
def test_a_malformed_npz_is_a_specific_4xx(app_client, data):
    body = data.draw(bad_npz(app_client.images))
    r = app_client.post("/pick", content=body, headers={"Content-Type": "application/x-npz"})
    _refused(r, 400, 422)


@FUZZ
@given(ctype=st.sampled_from(["text/plain", "application/json", "image/png", "multipart/form-data", "", "x/y"]),
       body=st.binary(max_size=200))
def test_a_wrong_content_type_or_broken_form_is_a_4xx(app_client, ctype, body):
    r = app_client.post("/pick", content=body, headers={"Content-Type": ctype} if ctype else {})
    _refused(r, 400, 415, 422)


@FUZZ
@given(frame=st.text(max_size=20), pose_format=st.text(max_size=20))
def test_an_unknown_frame_or_pose_format_is_a_422(app_client, frame, pose_format):
    if frame == "world" and pose_format == "vectors":
        return
    r = app_client.post("/pick", params={"frame": frame, "pose_format": pose_format},
                        content=encode_npz(app_client.images), headers={"Content-Type": "application/x-npz"})
    _refused(r, 422)


def test_sizes_and_lengths(app_client):
    big = b"\0" * (5 * 2**20)
    _refused(app_client.post("/pick", content=big, headers={"Content-Type": "application/x-npz"}), 413)
    _refused(app_client.post("/pick", content=iter([b"abc"]), headers={"Content-Type": "application/x-npz"}), 411)
    _refused(app_client.post("/pick", content=b"", headers={"Content-Type": "application/x-npz"}), 400)


@FUZZ
@given(pick_id=st.text(max_size=40))
def test_any_pick_id_is_found_or_404(app_client, pick_id):
    from urllib.parse import quote

    for suffix in ("", "/report"):
        r = app_client.get(f"/picks/{quote(pick_id, safe='')}{suffix}")
        assert r.status_code in (404, 405), r.text[:200]
