"""binpick serve (issue 34): the pick service's routes, its token, its queue and its files."""

from __future__ import annotations

import asyncio
import json
import re
import threading

import numpy as np
import pytest
from fastapi.testclient import TestClient

from binpick.client import encode_npz, encode_png
from binpick.service import PickPipeline, ServiceSettings, create_app
from binpick.service.metrics import reason_label
from binpick.service.payload import PICK_ROLES
from binpick.service.workers import QueueFull, WorkerPool

ID = re.compile(r"[0-9a-f]{16}")


@pytest.fixture(scope="module")
def pipeline(served_bundle):
    p = PickPipeline.from_bundle(served_bundle)
    p.warm()
    return p


@pytest.fixture(scope="module")
def images(pipeline):
    return {r: pipeline.scene.images[r] for r in PICK_ROLES}


def _files(images):
    return {r.replace("/", "_"): (f"{r.replace('/', '_')}.png", encode_png(a), "image/png") for r, a in images.items()}


@pytest.fixture(scope="module")
def client(pipeline, tmp_path_factory):
    data = tmp_path_factory.mktemp("service-data")
    app = create_app(pipeline, ServiceSettings(data_dir=data, keep=4))
    with TestClient(app, raise_server_exceptions=False) as c:
        c.data_dir = data
        yield c


@pytest.fixture(scope="module")
def answer(client, images):
    r = client.post("/pick", files=_files(images))
    assert r.status_code == 200, r.text
    return r.json()


def test_a_pick_is_the_result_json_of_the_pipeline_with_an_id(answer, pipeline, images):
    from binpick.pipeline import run

    assert ID.fullmatch(answer["id"]) and answer["frame"] == "world"
    direct = json.loads(run(pipeline.request_scene(images), pipeline.config, tables=pipeline.tables).to_json())
    assert answer["schema_version"] == direct["schema_version"]
    assert answer["ok"] == direct["ok"] and answer["reason"] == direct["reason"]
    assert answer["grasp"] == direct["grasp"] and answer["target"] == direct["target"]
    assert set(direct) - {"timings"} <= set(answer)
    st = answer["server_timings"]
    assert 0 < st["pipeline_s"] <= st["total_s"]


def test_a_pick_leaves_no_mesh_in_a_reference_cycle(pipeline, images):
    """A mesh in a reference cycle holds its ray-casting structure's native memory until Python's cyclic
    collector runs, which a service answering picks grew by some 1.3 MB a pick; a pick after the first
    leaves none (the part model is made once, and placed without a transformed copy)."""
    import gc

    import trimesh

    pipeline.pick(images)
    gc.collect()
    gc.set_debug(gc.DEBUG_SAVEALL)
    try:
        pipeline.pick(images)
        gc.collect()
        meshes = [o for o in gc.garbage if isinstance(o, trimesh.Trimesh)]
    finally:
        gc.set_debug(0)
        gc.garbage.clear()
    assert meshes == []


def test_an_npz_body_gives_the_same_pick_as_png_files(client, images, answer):
    r = client.post("/pick", content=encode_npz(images), headers={"Content-Type": "application/x-npz"})
    assert r.status_code == 200, r.text
    assert r.json()["grasp"] == answer["grasp"] and r.json()["id"] != answer["id"]


def test_the_answer_is_kept_in_memory_and_on_disk_whole(client, answer):
    r = client.get(f"/picks/{answer['id']}")
    assert r.status_code == 200 and r.json() == answer
    files = sorted(p.name for p in (client.data_dir / "picks").iterdir())
    assert f"{answer['id']}.json" in files and all(not f.startswith(".") for f in files)
    assert json.loads((client.data_dir / "picks" / f"{answer['id']}.json").read_text()) == answer


def test_the_report_is_made_on_request(client, answer):
    r = client.get(f"/picks/{answer['id']}/report")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "<html" in r.text.lower() and "data:image/png;base64" in r.text


def test_health_and_metrics(client, answer):
    h = client.get("/health").json()
    assert h["status"] == "ok" and h["images"]["stereo/left"]["width"] == 200 and h["frames"] == ["world", "camera"]
    text = client.get("/metrics").text
    n = int(re.search(r'binpick_requests_total\{method="POST",route="/pick",status="200"\} (\d+)', text).group(1))
    assert n >= 1
    count = int(re.search(r"binpick_pick_latency_seconds_count (\d+)", text).group(1))
    assert count == n
    assert re.search(r'binpick_pick_outcomes_total\{ok="(true|false)",reason="[a-z0-9 _-]+"\} \d+', text)
    assert 'binpick_pick_latency_seconds_bucket{le="+Inf"}' in text


def test_openapi_documents_the_routes(client):
    doc = client.get("/openapi.json").json()
    assert {"/pick", "/picks/{pick_id}", "/picks/{pick_id}/report", "/health", "/metrics"} <= set(doc["paths"])
    assert "multipart/form-data" in doc["paths"]["/pick"]["post"]["requestBody"]["content"]
    assert client.get("/docs").status_code == 200


@pytest.mark.parametrize(
    "path",
    [
        "/picks/..%2F..%2F..%2Fetc%2Fpasswd/report",
        "/picks/..%2Fsecret",
        "/picks/%2e%2e%2f%2e%2e%2fsecret",
        "/picks/....//....//secret",
        "/picks/0123456789abcdef0",
        "/picks/0123456789ABCDEF",
    ],
)
def test_no_request_names_a_path_outside_the_data_root(client, path):
    secret = client.data_dir / "secret.json"
    secret.write_text('{"leaked": true}')
    r = client.get(path)
    assert r.status_code == 404 and "leaked" not in r.text


def test_an_uploads_file_name_is_never_a_path(client, images, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    files = _files(images)
    files["photometric_0"] = ("../../../evil.png", files["photometric_0"][1], "image/png")
    files["stereo_left"] = ("/tmp/evil2.png", b"not a png", "image/png")
    r = client.post("/pick", files=files)
    assert r.status_code == 415
    assert not list(tmp_path.rglob("evil*")) and not list(tmp_path.parent.glob("evil*"))


def test_unknown_frames_and_formats_are_refused_before_any_work(client, images):
    r = client.post("/pick?frame=base", files=_files(images))  # the bundle has no hand-eye calibration
    assert r.status_code == 422 and "frame 'base'" in r.json()["error"] and "hand-eye" in r.json()["error"]
    r = client.post("/pick?frame=flange", files=_files(images))
    assert r.status_code == 422 and "frame 'flange'" in r.json()["error"]
    r = client.post("/pick?pose_format=quaternions", files=_files(images))
    assert r.status_code == 422 and "pose_format" in r.json()["error"]


def test_the_grasp_pose_comes_in_the_frame_and_format_asked(served_bundle, images, tmp_path):
    import shutil

    from scipy.spatial.transform import Rotation

    from binpick.geometry.poses import parse_pose
    from binpick.pipeline.cameras import CALIBRATION_SCHEMA, write_calibration

    cell = shutil.copytree(served_bundle, tmp_path / "cell")
    world_from_base = np.eye(4)
    world_from_base[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    world_from_base[:3, 3] = [500.0, -200.0, 30.0]
    write_calibration(cell, {"schema": CALIBRATION_SCHEMA, "robot": {"world_from_base": world_from_base.tolist()}})
    p = PickPipeline.from_bundle(cell)
    with TestClient(create_app(p, ServiceSettings(data_dir=tmp_path / "d")), raise_server_exceptions=False) as c:
        assert c.get("/health").json()["frames"] == ["base", "world", "camera"]
        base = c.post("/pick?frame=base&pose_format=quaternion", files=_files(images)).json()
        world = c.post("/pick?frame=world&pose_format=vectors", files=_files(images)).json()
        default = c.post("/pick", files=_files(images)).json()
    assert base["ok"] and base["frame"] == "base" and base["pose_format"] == "quaternion"
    pose = base["grasp"]["pose"]
    assert pose["frame"] == "base" and set(pose) == {"frame", "format", "position", "quaternion_xyzw"}
    m = parse_pose(pose, "quaternion")
    w = world["grasp"]["pose"]
    # the base pose taken back to the world is the grasp the world answer gives in vectors
    np.testing.assert_allclose((world_from_base @ m)[:3, 3], w["position_mm"], atol=1e-6)
    np.testing.assert_allclose((world_from_base @ m)[:3, 2], w["approach"], atol=1e-9)
    np.testing.assert_allclose(w["position_mm"], world["grasp"]["position_mm"], atol=1e-9)
    # unasked, the answer is in the server's robot.frame (base) and robot.pose_format (matrix)
    assert default["frame"] == "base" and default["grasp"]["pose"]["format"] == "matrix"
    np.testing.assert_allclose(default["grasp"]["pose"]["matrix"], m, atol=1e-6)


def test_a_token_is_required_when_set(pipeline, images):
    app = create_app(pipeline, ServiceSettings(token="s3cret"))
    with TestClient(app, raise_server_exceptions=False) as c:
        assert c.get("/health").status_code == 200
        for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": "Basic s3cret"}):
            r = c.post("/pick", content=encode_npz(images), headers={"Content-Type": "application/x-npz", **headers})
            assert r.status_code == 401, headers
            assert c.get("/metrics", headers=headers).status_code == 401
        r = c.get("/metrics", headers={"Authorization": "Bearer s3cret"})
        assert r.status_code == 200


def test_serving_off_loopback_needs_a_token(served_bundle, capsys, monkeypatch):
    from binpick.cli import main
    from binpick.service.server import is_loopback

    monkeypatch.delenv("BINPICK_TOKEN", raising=False)
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1") and is_loopback("127.8.0.1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.4") and not is_loopback("cell.local")
    assert main(["serve", str(served_bundle), "--host", "0.0.0.0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "give a token" in err[0]


def test_a_full_queue_answers_429_with_retry_after(pipeline, images, monkeypatch):
    import httpx

    gate = threading.Event()
    real = pipeline.pick

    def held(imgs):
        gate.wait(30)
        return real(imgs)

    app = create_app(pipeline, ServiceSettings(workers=1, queue_size=1))
    monkeypatch.setattr(pipeline, "pick", held)
    body = encode_npz(images)

    async def go():
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as c:
            def post():
                return c.post("/pick", content=body, headers={"Content-Type": "application/x-npz"})

            first = asyncio.ensure_future(post())
            second = asyncio.ensure_future(post())
            while app.state.pool.waiting + app.state.pool.running < 2:
                await asyncio.sleep(0.01)
            third = await post()
            gate.set()
            return await first, await second, third

    a, b, c = asyncio.run(go())
    assert a.status_code == 200 and b.status_code == 200
    assert c.status_code == 429 and int(c.headers["Retry-After"]) >= 1 and "busy" in c.json()["error"]
    app.state.pool.close()


def test_the_worker_pool_runs_in_order_and_refuses_beyond_its_queue():
    gate = threading.Event()
    pool = WorkerPool(1, 2)
    futures = [pool.submit(lambda k=k: gate.wait(10) and k) for k in range(3)]
    with pytest.raises(QueueFull) as e:
        pool.submit(lambda: 0)
    assert e.value.retry_after >= 1
    gate.set()
    assert [f.result(10) for f in futures] == [0, 1, 2]
    err = pool.submit(lambda: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        err.result(10)
    pool.close()


def test_reason_labels_are_few():
    assert reason_label("") == "ok"
    assert reason_label("no target region: no region of the part's size (3 regions)") == "no target region"
    assert reason_label("no collision-free grasp: all 12 collide (and on 2 more target regions)") == (
        "no collision-free grasp"
    )


def test_the_client_and_pick_command_over_the_app(client, images, answer, served_bundle, tmp_path, monkeypatch):
    """binpick.client and ``binpick pick`` against the app, sent through the test client (no socket)."""
    import binpick.client
    from binpick.cli import main

    with binpick.client.PickClient("http://testserver", http=client) as c:
        got = c.pick(images, encoding="png")
        assert got["grasp"] == answer["grasp"] and c.result(got["id"]) == got
        assert c.health()["status"] == "ok"
    real = binpick.client.PickClient
    monkeypatch.setattr(binpick.client, "PickClient", lambda url, **kw: real(url, http=client))
    out = tmp_path / "answer.json"
    code = main(["pick", str(served_bundle), "--url", "http://testserver", "--out", str(out)])
    assert code == (0 if answer["ok"] else 1)
    assert json.loads(out.read_text())["grasp"] == answer["grasp"]
    assert not list(tmp_path.glob(".*"))


def test_images_decode_as_the_bundle_holds_them(pipeline, images):
    import imageio.v3 as iio

    from binpick.service.payload import decode_image, decode_npz

    specs = pipeline.specs()
    for role, a in images.items():
        assert np.array_equal(decode_image(encode_png(a), specs[role], source=role), a)
        tif = bytes(iio.imwrite("<bytes>", a, extension=".tif"))
        assert np.array_equal(decode_image(tif, specs[role], source=role), a)
    back = decode_npz(encode_npz(images), specs)
    assert all(np.array_equal(back[r], images[r]) for r in PICK_ROLES)


def test_a_taken_port_and_broken_tables_are_one_line(served_bundle, tmp_path):
    import shutil
    import socket

    from binpick.errors import BinpickError
    from binpick.service.server import check_address

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        with pytest.raises(BinpickError, match=r"cannot listen on 127\.0\.0\.1"):
            check_address("127.0.0.1", s.getsockname()[1])
    broken = tmp_path / "cell"
    shutil.copytree(served_bundle, broken)
    data = (broken / "tables" / "stereo.npz").read_bytes()
    (broken / "tables" / "stereo.npz").write_bytes(data[: len(data) // 3])
    with pytest.raises(BinpickError, match="tables"):
        PickPipeline.from_bundle(broken)


def test_the_bundles_robot_calibration_reaches_every_pick(served_bundle, images, tmp_path):
    import shutil

    from binpick.pipeline.cameras import CALIBRATION_SCHEMA, write_calibration

    cell = shutil.copytree(served_bundle, tmp_path / "cell")
    world_from_base = np.eye(4)
    world_from_base[:3, 3] = [500.0, -200.0, 0.0]
    write_calibration(cell, {"schema": CALIBRATION_SCHEMA, "robot": {"world_from_base": world_from_base.tolist()}})
    p = PickPipeline.from_bundle(cell)
    assert p.cell is not None
    result, _ = p.pick(images)
    assert result.ok, result.reason
    g = result.to_dict()["grasp"]
    base = np.asarray(g["pose_base"]["matrix"])
    world = np.asarray(g["pose_world"]["matrix"])
    np.testing.assert_allclose(base[:3, 3], world[:3, 3] - [500.0, -200.0, 0.0], atol=1e-9)
