"""The HTML report of one pick, the PLY and JSON results, and the page as headless Chromium shows it."""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import re
import shutil
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from binpick.errors import InputError
from binpick.pipeline.result import Intermediates

SECTIONS = ("summary", "images", "needles", "segment", "egi", "prism", "grasp", "numbers")
FIGURES = (
    "photometric_images", "stereo_pair", "needle_diagram", "normal_map", "region_map", "detailed_needles", "egi",
    "disparity", "elevation", "footprints_elevation", "grasp_on_image",
)
DATA_URI = re.compile(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'")
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
)


@pytest.fixture(scope="module")
def scene():
    import binpick as bp

    return bp.sim.make_scene(1, 4, width=160, height=120, spp=8)  # a pile with scored grasps: both outcomes are drawn


@pytest.fixture(scope="module")
def result(scene):
    import binpick as bp

    return bp.pipeline.run(scene)


def _both_outcomes(result):
    """The run as a pick and as "nothing to pick", whichever it was: the grasp kept or dropped from the plan."""
    from binpick.grasp import GraspPlan

    plan = result.intermediates.plan
    if result.ok:
        reason = "all configurations collide (made for the test)"
        dropped = GraspPlan(None, plan.scored, reason, plan.pose, plan.gripper)
        nothing = dataclasses.replace(result, ok=False, reason=f"no collision-free grasp: {reason}", grasp=None,
                                      intermediates=dataclasses.replace(result.intermediates, plan=dropped))
        return result, nothing
    best = plan.scored.grasp(int(np.argmax(plan.scored.clearance)))
    best = dataclasses.replace(best, clearance=abs(best.clearance) + 1.0)
    chosen = GraspPlan(best, plan.scored, "", plan.pose, plan.gripper)
    pick = dataclasses.replace(result, ok=True, reason="", grasp=best,
                               intermediates=dataclasses.replace(result.intermediates, plan=chosen))
    return pick, result


@pytest.fixture(scope="module")
def reports(result, scene, tmp_path_factory):
    """The report of the run as a pick and as "nothing to pick" (one of them is the real run), written once."""
    from binpick.io.results import write_ply, write_result_json
    from binpick.report.html import write_report

    out = {}
    pick, nothing = _both_outcomes(result)
    for name, res in (("nothing", nothing), ("pick", pick)):
        folder = tmp_path_factory.mktemp(f"report-{name}")
        write_result_json(res, folder / "result.json")
        write_ply(res.intermediates.elevation, folder / "elevation.ply")
        t0 = time.perf_counter()
        write_report(res, folder, scene=scene)
        out[name] = folder
        print(f"report of {name!r} in {time.perf_counter() - t0:.1f} s: {folder / 'report.html'}")
    return out


def _decoded_pngs(page: str) -> list[bytes]:
    return [base64.b64decode(b64, validate=True) for b64 in DATA_URI.findall(page)]


@pytest.mark.parametrize("name", ["nothing", "pick"])
def test_report_has_every_section_and_figure(reports, result, name):
    from PIL import Image

    folder = reports[name]
    page = (folder / "report.html").read_text(encoding="utf-8")
    for s in SECTIONS:
        assert f"id='{s}'" in page, f"section {s!r} missing from the {name} report"
    for f in FIGURES:
        assert f"id='fig-{f}'" in page, f"figure {f!r} missing from the {name} report"
    strategy = result.intermediates.plan.scored.strategy
    assert f"id='fig-{'clearance_map' if strategy == 'ring3d' else 'clearance_profile'}'" in page
    assert "not drawn:" not in page
    assert "Errors against the bundle" in page and "attitude error" in page
    assert "Wall time per stage" in page and "latency" in page
    # self-contained: no script, nothing fetched
    assert "<script" not in page.lower()
    assert not re.search(r"(src|href)=['\"]?(https?:)?//", page)
    pngs = _decoded_pngs(page)
    files = sorted((folder / "figures").glob("*.png"))
    assert len(pngs) == len(files) == page.count("<img ")
    for data in pngs:
        assert data.startswith(b"\x89PNG\r\n\x1a\n")
        with Image.open(io.BytesIO(data)) as im:
            im.verify()
            assert im.size[0] > 100 and im.size[1] > 100
    assert {f.read_bytes() for f in files} == set(pngs)


def test_report_says_why_nothing_was_picked(reports):
    page = (reports["nothing"] / "report.html").read_text(encoding="utf-8")
    assert "Nothing to pick — no collision-free grasp" in page
    assert "No collision-free grasp" in page
    assert "least colliding" in page
    pick = (reports["pick"] / "report.html").read_text(encoding="utf-8")
    assert "Pick: a collision-free grasp" in pick and "The chosen grasp configuration" in pick
    assert "finger clearance" in pick


def test_report_of_a_result_that_stopped_at_segmentation(result, tmp_path):
    from binpick.report.html import write_report

    i = result.intermediates
    kept = Intermediates(images=i.images, camera=i.camera, needle=i.needle, disparity=i.disparity,
                         elevation=i.elevation, model=i.model)
    early = dataclasses.replace(result, ok=False, reason="no target region: every region is too small", target=None,
                                attitude=None, pose=None, grasp=None, candidates={}, intermediates=kept)
    page = write_report(early, tmp_path).read_text(encoding="utf-8")
    assert "Nothing to pick — no target region: every region is too small" in page
    assert "id='fig-needle_diagram'" in page and "id='fig-elevation'" in page
    assert "id='fig-grasp_on_image'" not in page and "id='fig-egi'" not in page
    assert "Errors against" not in page
    assert len(_decoded_pngs(page)) == len(list((tmp_path / "figures").glob("*.png")))


def test_ply_parses_back(result, tmp_path):
    import trimesh

    from binpick.io.results import elevation_mesh, write_ply

    elev = result.intermediates.elevation
    known = int(np.isfinite(elev.grid).sum())
    vertices, faces = elevation_mesh(elev)
    mesh = trimesh.load(write_ply(elev, tmp_path / "e.ply"), process=False)
    assert isinstance(mesh, trimesh.Trimesh)
    assert len(mesh.vertices) == known and len(mesh.faces) == len(faces) > 0
    np.testing.assert_allclose(mesh.vertices, vertices, atol=1e-4)
    i, j = np.nonzero(np.isfinite(elev.grid))
    np.testing.assert_allclose(mesh.vertices[:, 0], elev.origin[0] + j * elev.step, atol=1e-3)
    np.testing.assert_allclose(mesh.vertices[:, 2], elev.grid[i, j], atol=1e-4)
    assert np.mean(mesh.face_normals[:, 2] > 0) > 0.9  # wound counter-clockwise from above: normals up
    cloud = trimesh.load(write_ply(elev, tmp_path / "c.ply", mesh=False), process=False)
    assert len(cloud.vertices) == known


def test_ply_skips_unknown_cells():
    from binpick.io.results import elevation_mesh
    from binpick.prism import ElevationMap

    grid = np.array([[0.0, 1.0, 2.0], [3.0, np.nan, 5.0], [6.0, 7.0, 8.0]])
    vertices, faces = elevation_mesh(ElevationMap.from_grid(grid, (10.0, 20.0), 2.0))
    assert len(vertices) == 8 and len(faces) == 0  # every cell square touches the hole
    vertices, faces = elevation_mesh(ElevationMap.from_grid(np.zeros((3, 4)), (0.0, 0.0), 1.0))
    assert len(vertices) == 12 and len(faces) == 2 * 2 * 3


def test_result_json_round_trip(result, tmp_path):
    from binpick.io.results import write_result_json

    d = json.loads(write_result_json(result, tmp_path / "r.json").read_text())
    assert d == json.loads(result.to_json())
    assert d["ok"] is result.ok and "schema_version" in d


def test_grasp_on_image_checks_the_camera(result):
    from binpick.report.overlay import finger_volumes, grasp_on_image

    inter = result.intermediates
    plan = inter.plan
    g = plan.scored.grasp(0)
    vols = finger_volumes(g, plan.gripper)
    assert vols.shape == (2, 2, 4, 3)
    # the back face is the fingertip moved against the approach by the finger length
    np.testing.assert_allclose(vols[:, 1] - vols[:, 0], np.broadcast_to(-plan.gripper.finger_length * g.approach,
                                                                        (2, 4, 3)))
    with pytest.raises(InputError, match="camera"):
        grasp_on_image(inter.images[:, :60, :80], inter.camera, g, plan.gripper)


# ---------------------------------------------------------------- headless Chromium


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


class _DevTools:
    """A minimal Chrome DevTools protocol client over one page's websocket."""

    def __init__(self, ws) -> None:
        self.ws = ws
        self.next_id = 0
        self.events: list[dict] = []

    def call(self, method: str, timeout: float = 15.0, **params) -> dict:
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        end = time.monotonic() + timeout
        while True:
            msg = json.loads(self.ws.recv(timeout=max(end - time.monotonic(), 0.01)))
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def wait_for(self, event: str, timeout: float = 20.0) -> dict:
        end = time.monotonic() + timeout
        while True:
            msg = json.loads(self.ws.recv(timeout=max(end - time.monotonic(), 0.01)))
            self.events.append(msg)
            if msg.get("method") == event:
                return msg

    def errors(self) -> list[str]:
        out = []
        for e in self.events:
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append("console: " + " ".join(str(a.get("value", a.get("description"))) for a in p["args"]))
            elif m == "Runtime.exceptionThrown":
                out.append("exception: " + p["exceptionDetails"].get("text", ""))
            elif m == "Log.entryAdded" and p["entry"].get("level") == "error":
                out.append(f"log ({p['entry'].get('source')}): {p['entry'].get('text')}")
        return out


def _launch(chrome: str, profile: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([chrome, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def check_page(chrome: str, pages: list[Path], profile: Path) -> list[dict]:
    """Load each page in one headless Chromium; its console errors and images, as the browser saw them."""
    from websockets.sync.client import connect

    proc = _launch(chrome, profile, "--remote-debugging-port=0", "about:blank")
    try:
        port_file = profile / "DevToolsActivePort"
        end = time.monotonic() + 20
        while not (port_file.exists() and port_file.read_text().strip()):
            if time.monotonic() > end or proc.poll() is not None:
                raise RuntimeError("Chromium did not open its DevTools port")
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            targets = json.load(r)
        page_target = next(t for t in targets if t.get("type") == "page")
        seen = []
        with connect(page_target["webSocketDebuggerUrl"], max_size=None, open_timeout=10) as ws:
            dt = _DevTools(ws)
            for m in ("Runtime.enable", "Log.enable", "Page.enable"):
                dt.call(m)
            for page in pages:
                dt.events.clear()
                dt.call("Page.navigate", url=page.resolve().as_uri())
                dt.wait_for("Page.loadEventFired")
                probe = ("JSON.stringify({title: document.title, sections: document.querySelectorAll('h2').length, "
                         "images: Array.from(document.images, i => [i.alt, i.complete, i.naturalWidth])})")
                value = dt.call("Runtime.evaluate", expression=probe, returnByValue=True)["result"]["value"]
                seen.append({"page": page, "errors": dt.errors(), **json.loads(value)})
        return seen
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def screenshot(chrome: str, page: Path, png: Path, profile: Path, *, size: str = "1280,2000") -> None:
    """Chromium's own ``--screenshot`` of the page."""
    proc = _launch(chrome, profile, f"--screenshot={png}", f"--window-size={size}", page.resolve().as_uri())
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise


def test_report_in_headless_chromium(reports, tmp_path):
    chrome = _chromium()
    if chrome is None:
        pytest.skip("no Chromium on PATH (Debian: apt-get install chromium); report browser check skipped")
    from PIL import Image

    pages = [reports["nothing"] / "report.html", reports["pick"] / "report.html"]
    # a control, to show that the check sees what it looks for: one image broken, one console error
    page = pages[0].read_text(encoding="utf-8")
    spoilt = DATA_URI.sub(lambda m: "src='data:image/png;base64,AAAA'", page, count=1)
    control = tmp_path / "control.html"
    control.write_text(spoilt.replace("</body>", "<script>console.error('control error')</script></body>"))
    *seen_pages, seen_control = check_page(chrome, [*pages, control], tmp_path / "profile")
    assert any("control error" in e for e in seen_control["errors"]), seen_control["errors"]
    assert sum(not (c and w > 0) for _, c, w in seen_control["images"]) == 1
    for seen in seen_pages:
        assert seen["errors"] == [], f"{seen['page']}: {seen['errors']}"
        assert seen["title"].startswith("binpick")
        assert seen["sections"] >= len(SECTIONS)
        assert len(seen["images"]) >= len(FIGURES)
        broken = [alt for alt, complete, width in seen["images"] if not (complete and width > 0)]
        assert broken == [], f"{seen['page']}: images that did not load: {broken}"
    png = tmp_path / "report.png"
    screenshot(chrome, pages[1], png, tmp_path / "profile-shot")
    with Image.open(png) as im:
        assert im.size == (1280, 2000)
        assert len(np.unique(np.asarray(im.convert("L").resize((64, 100))))) > 20  # not a blank page
    print(f"screenshot: {png}")
