"""Tests of the border editor (stages/edit.py, stages/edit_server.py, ``dde-edit``).

Oracles: an edit sent to the server's API gives, to the bit, the mesh that
``extrapolate=polygon`` gives with the same polygon; the saved polygon replayed through
``dde-pipeline`` gives the saved mesh; refused borders (crossing themselves, cutting the
scan apart) leave the last good state exactly as it was; undo and redo give back the
earlier states' meshes; in a real headless Chromium, a dragged border point moves the
border, and Save writes the files.
"""
from __future__ import annotations

import base64
import json
import shlex
import subprocess
import sys
import urllib.error
import urllib.request

import numpy as np
import pytest

from _browser import find_chromium
from conftest import ROOT, compose, disc, shared


def _height(UV):
    return 0.3 * np.sin(1.5 * UV[:, 0]) * np.cos(UV[:, 1]) + 0.2 * UV[:, 0] ** 2


@pytest.fixture(scope="module")
def disc_scan(tmp_path_factory):
    """A height field over a disc: one open border (a scan's edge)."""
    from stages.io import write_mesh
    UV, F = disc(1.0, 0.004, 60)
    path = tmp_path_factory.mktemp("scan") / "disc.ply"
    write_mesh(path, np.c_[UV, _height(UV)], F)
    return path


def _session(path, extra=()):
    from stages.edit import EditSession
    over = [f"input={path}", "extrapolate=polygon", *extra]
    return EditSession(compose(over), over)


def _wavy(session, amp=0.12):
    """The original border pushed out on three lobes and pulled in between: an edit that
    both extends and crops."""
    P = session.original
    c = P.mean(axis=0)
    th = np.arctan2(P[:, 1] - c[1], P[:, 0] - c[0])
    return c + (1.0 + amp * np.cos(3 * th))[:, None] * (P - c)


class Client:
    """The server's JSON API, over HTTP on the loopback, in this process."""

    def __init__(self, server):
        self.url = server.url.rstrip("/")

    def call(self, path, body=None, headers=None):
        data = None if body is None else json.dumps(body).encode()
        h = {"Content-Type": "application/json"} if body is not None else {}
        h.update(headers or {})
        req = urllib.request.Request(self.url + path, data=data, headers=h, method="POST" if data else "GET")
        try:
            with urllib.request.urlopen(req, timeout=120) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as exc:
            return exc.code, json.loads(exc.read())


def _mesh(view):
    m = view["mesh"]
    V = np.frombuffer(base64.b64decode(m["vertices"]), dtype="<f4").reshape(-1, 3)
    F = np.frombuffer(base64.b64decode(m["faces"]), dtype="<u4").reshape(-1, 3)
    return V, F


@pytest.fixture()
def served(disc_scan, tmp_path):
    from stages.edit_server import EditServer
    s = _session(disc_scan)
    srv = EditServer(s, tmp_path / "saved").start()
    yield s, Client(srv), tmp_path
    srv.stop()


def _batch(path, polygon_file, border, out, extra=()):
    from stages.io import read_mesh
    from stages.pipeline import run_pipeline
    rep = run_pipeline(compose([f"input={path}", "extrapolate=polygon", f"extrapolate.polygon_file={polygon_file}",
                                f"extrapolate.borders=[{border}]", *extra]), out)
    assert rep["status"] == "ok"
    return read_mesh(rep["output"]["path"])[:2], rep


# ---------------------------------------------------------------------------- the engine
@pytest.mark.parametrize("scan", ["disc", "face_scan.off"])
def test_an_edit_gives_the_mesh_of_extrapolate_polygon(scan, disc_scan, tmp_path):
    """Through the HTTP API: the session's mesh after an edit is the batch's with the
    same polygon file, to the bit."""
    from stages.edit_server import EditServer
    path = disc_scan if scan == "disc" else shared(scan)
    s = _session(path)
    srv = EditServer(s, tmp_path / "saved").start()
    try:
        api = Client(srv)
        code, chart = api.call("/api/chart")
        assert code == 200 and chart["border"] == s.border
        poly = _wavy(s, 0.12 if scan == "disc" else 0.05)  # within the chart's rings
        code, view = api.call("/api/edit", {"polygon": poly.tolist()})
        assert code == 200 and view["edited"]
        assert view["info"]["new_vertices"] > 0 and view["info"]["removed_faces"] > 0  # extends and crops
    finally:
        srv.stop()
    pf = tmp_path / "poly.json"
    pf.write_text(json.dumps({"border": s.border, "chart_rings": s.rings, "polygon_uv": poly.tolist()}))
    (V, F), _ = _batch(path, pf, s.border, tmp_path / "batch")
    st = s.current.state
    assert np.array_equal(F, st.F) and np.array_equal(V, st.V)
    Vv, Fv = _mesh(view)  # what the 3D view got
    assert np.array_equal(Fv, st.F) and np.allclose(Vv, st.V, rtol=1e-6, atol=1e-6 * s.base.diag)
    assert st.V.shape[0] != s.base.V.shape[0]


def test_old_vertices_do_not_move_and_an_outward_border_extends(served):
    s, api, _ = served
    P = s.original
    c = P.mean(axis=0)
    code, view = api.call("/api/edit", {"polygon": (c + 1.15 * (P - c)).tolist()})
    assert code == 200
    st = s.current.state
    n0 = s.base.V.shape[0]
    assert view["info"]["removed_faces"] == 0
    assert np.array_equal(st.V[:n0], s.base.V)  # old vertices first, unchanged
    assert view["info"]["new_vertices"] == st.V.shape[0] - n0 > 0
    from dde.topology import boundary_loops
    loops = boundary_loops(st.F, st.V.shape[0])
    assert len(loops) == 1 and np.all(loops[0].vertices >= n0)  # the border is the new one


def test_offset_all_moves_the_border_by_the_distance(served):
    s, api, _ = served
    from dde.skinny import distance_to_polygon
    loop3d = s.base.V[s.base.loops[s.border].vertices]
    code, view = api.call("/api/offset", {"distance_mean_edges": 2.0})
    assert code == 200 and view["info"]["removed_faces"] == 0
    d = 2.0 * s.base.mean_edge_length
    assert view["info"]["border_moved"]["median"] == pytest.approx(d, rel=0.25)
    code, view2 = api.call("/api/offset", {"distance_mean_edges": -2.0})  # and back in
    assert code == 200
    st = s.current.state
    from dde.topology import boundary_loops
    rim = st.V[boundary_loops(st.F, st.V.shape[0])[0].vertices]
    assert np.median(distance_to_polygon(rim, loop3d)) < 0.3 * d
    code, bad = api.call("/api/offset", {"distance_mean_edges": 0})
    assert code == 422 and "non-zero" in bad["error"]


def test_extend_then_crop_back_on_a_real_scan():
    """The way a user tries it: the face scan's border moved out, then back in past where it
    was; both accepted, the second a crop with no new triangle thinner than the guard."""
    s = _session(shared("face_scan.off"))
    out = s.offset(2.0)
    assert out.info["new_vertices"] > 0 and out.info["removed_faces"] == 0
    back = s.offset(-3.0)
    assert back.info["removed_faces"] > 0
    ext = next(x for b, _, x in back.state.extensions if b == s.border)
    assert ext.info["min_new_angle_deg"] >= s.opts.min_new_angle_deg


def test_refused_borders_keep_the_last_good_state(disc_scan, tmp_path):
    from stages.edit_server import EditServer
    s = _session(disc_scan, ["extrapolate.chart_rings=20", "extrapolate.max_chart_rings=20"])  # the whole disc
    srv = EditServer(s, tmp_path).start()
    try:
        api = Client(srv)
        code, good = api.call("/api/edit", {"polygon": _wavy(s).tolist()})
        assert code == 200
        kept_V, kept_F = s.current.state.V.copy(), s.current.state.F.copy()
        P = s.original
        c = P.mean(axis=0)
        bow = P.copy()
        bow[[3, 20]] = bow[[20, 3]]  # two points swapped: the border crosses itself
        waist = c + np.c_[P[:, 0] - c[0], (P[:, 1] - c[1]) * np.clip(np.abs(P[:, 0] - c[0]) / 0.9, 0.02, 1)]
        cases = [(bow, "crosses itself"), (waist, "cuts the surface apart"), ([[0, 0], [1, 1]], "3 or more"),
                 ("nonsense", "list of [u, v] points")]
        for poly, msg in cases:
            code, r = api.call("/api/edit", {"polygon": poly.tolist() if isinstance(poly, np.ndarray) else poly})
            assert code == 422 and msg in r["error"], r["error"]
            assert r["state"]["polygon"] == good["polygon"] and r["state"]["pos"] == good["pos"]
            assert np.array_equal(s.current.state.V, kept_V) and np.array_equal(s.current.state.F, kept_F)
    finally:
        srv.stop()
    s2 = _session(disc_scan)  # the default chart: a ring of 6 face rings, a deep crop says what to do
    P = s2.original
    c = P.mean(axis=0)
    from stages.edit import EditRefused
    with pytest.raises(EditRefused, match="chart_rings"):
        s2.edit(c + 0.3 * (P - c))


def test_undo_and_redo_give_back_the_earlier_meshes(served):
    s, api, _ = served
    code, r = api.call("/api/undo", {})
    assert code == 422 and r["error"] == "nothing to undo"
    P = s.original
    c = P.mean(axis=0)
    _, a = api.call("/api/edit", {"polygon": (c + 1.1 * (P - c)).tolist()})
    Va = s.current.state.V.copy()
    _, b = api.call("/api/edit", {"polygon": _wavy(s).tolist()})
    Vb = s.current.state.V.copy()
    assert not np.array_equal(Va.shape, Vb.shape) or not np.array_equal(Va, Vb)
    code, u = api.call("/api/undo", {})
    assert code == 200 and u["polygon"] == a["polygon"] and np.array_equal(s.current.state.V, Va)
    assert u["can_redo"]
    code, u0 = api.call("/api/undo", {})
    assert not u0["edited"] and np.array_equal(s.current.state.V, s.base.V)
    api.call("/api/redo", {})
    code, rr = api.call("/api/redo", {})
    assert rr["polygon"] == b["polygon"] and np.array_equal(s.current.state.V, Vb) and not rr["can_redo"]
    _, c2 = api.call("/api/undo", {})  # an edit after an undo drops the redo branch
    api.call("/api/edit", {"polygon": (c + 1.05 * (P - c)).tolist()})
    code, r = api.call("/api/redo", {})
    assert code == 422 and r["error"] == "nothing to redo"


def test_save_writes_a_polygon_that_dde_pipeline_replays(served):
    s, api, tmp = served
    code, r = api.call("/api/save", {})
    assert code == 422 and "not been edited" in r["error"]
    api.call("/api/edit", {"polygon": _wavy(s).tolist()})
    code, r = api.call("/api/save", {})
    assert code == 200
    saved = r["saved"]
    assert saved["matches_session"] is True
    from stages.extrapolate import load_polygon
    from stages.io import read_mesh
    uv, border, rings = load_polygon(saved["polygon"])
    assert np.array_equal(uv, s.current.polygon) and border == s.border and rings == s.rings
    rep = json.loads(open(saved["report"]).read())
    assert rep["status"] == "ok" and rep["extrapolation"]["mode"] == "polygon"
    # the replay command, as a user runs it (the console script's module, in a fresh process)
    args = shlex.split(saved["replay"])
    assert args[0] == "dde-pipeline"
    args = [a if not a.startswith("output_dir=") else f"output_dir={tmp / 'replay'}" for a in args[1:]]
    p = subprocess.run([sys.executable, "-m", "stages.cli", *args], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    V1, F1 = read_mesh(saved["mesh"])[:2]
    V2, F2 = read_mesh(next((tmp / "replay").glob("*.ply")))[:2]
    assert np.array_equal(V1, V2) and np.array_equal(F1, F2)
    assert np.array_equal(V1, s.current.state.V)


def test_a_saved_polygon_starts_a_new_session_where_the_last_one_stopped(served, disc_scan):
    s, api, tmp = served
    api.call("/api/edit", {"polygon": _wavy(s).tolist()})
    _, r = api.call("/api/save", {"output_dir": str(tmp / "first")})
    s2 = _session(disc_scan, [f"extrapolate.polygon_file={r['saved']['polygon']}"])
    assert s2.edits == 1 and s2.pos == 1 and np.array_equal(s2.current.polygon, s.current.polygon)
    assert np.array_equal(s2.current.state.V, s.current.state.V)
    assert np.array_equal(s2.current.state.F, s.current.state.F)
    assert s2.undo().polygon is None  # undo goes back to the scan before the edit


def test_the_server_answers_only_loopback_hosts_and_json_posts(served):
    s, api, _ = served
    code, r = api.call("/api/state", headers={"Host": "evil.example:80"})
    assert code == 403
    req = urllib.request.Request(api.url + "/api/undo", data=b"a=1", method="POST",
                                 headers={"Content-Type": "application/x-www-form-urlencoded"})
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(req, timeout=30)
    assert e.value.code == 415
    for bad in ("/static/../edit.py", "/static/%2e%2e/edit.py", "/nothing"):
        code, _ = api.call(bad)
        assert code == 404
    with urllib.request.urlopen(api.url + "/", timeout=30) as r:
        page = r.read().decode()
    assert "/static/app.js" in page and "http" not in page.replace("http://www.w3.org", "")  # no CDN
    for name in ("app.js", "viewer.js"):
        with urllib.request.urlopen(f"{api.url}/static/{name}", timeout=30) as r:
            js = r.read().decode()
        assert "https://" not in js and "http://" not in js.replace("http://www.w3.org/2000/svg", "")
    assert s.edits == 0


def test_dde_edit_command_errors_are_one_line_with_status_2(tmp_path, capsys):
    from conftest import DATA
    from stages.edit_server import main
    assert main(["--no-browser"]) == 2
    assert main([f"input={tmp_path / 'missing.ply'}", "--no-browser"]) == 2
    # the demo scan: its five loops are all holes the holes stage fills, so no border to edit
    assert main([f"input={DATA / 'bunny_5k_holes.ply'}", "--no-browser"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(e.startswith("dde-edit: error: ") for e in err)
    assert "no input mesh" in err[0] and "missing.ply" in err[1]
    assert "no open border" in err[2] and "extrapolate.borders=[<loop id>]" in err[2] and "0 (22 edges)" in err[2]


# ---------------------------------------------------------------------------- the browser
@pytest.mark.skipif(find_chromium() is None,
                    reason="headless Chromium is not installed (Debian: apt-get install chromium, or "
                           "`make test-browser`; or set DDE_CHROMIUM=/path/to/chrome): the end-to-end "
                           "browser test drives it over the DevTools protocol")
def test_in_a_real_browser_a_dragged_point_moves_the_border_and_save_writes(served, record_property, capsys):
    from _browser import Chromium
    exe = find_chromium()
    s, api, tmp = served
    srv_url = api.url + "/"
    with Chromium(exe) as b:
        b.goto(srv_url)
        b.wait_for("window.dde && (window.dde.ready || window.dde.lastError !== null)", 60, "the page to load")
        assert b.eval("window.dde.lastError") is None
        assert b.eval("document.querySelectorAll('circle.pt').length") == s.original.shape[0]
        gl = b.eval("!!document.getElementById('gl').getContext('webgl2')")
        # a point of the border and the centre of the border, on the screen
        x, y, mx, my = b.eval("""(() => {
            const r = (e) => { const b = e.getBoundingClientRect(); return [b.x + b.width / 2, b.y + b.height / 2]; };
            const pts = [...document.querySelectorAll('circle.pt')].map(r);
            const c = pts.reduce((a, p) => [a[0] + p[0] / pts.length, a[1] + p[1] / pts.length], [0, 0]);
            return [...pts[0], ...c]; })()""")
        d = float(np.hypot(x - mx, y - my))
        tx, ty = x + 40 * (x - mx) / d, y + 40 * (y - my) / d  # 40 px outward
        b.drag(x, y, tx, ty)
        b.wait_for("window.dde.updates >= 1 && !window.dde.busy", 60, "the edit to come back")
        assert b.eval("window.dde.lastError") is None
        assert s.edits == 1 and s.current.polygon is not None
        moved = np.linalg.norm(s.current.polygon - s.original, axis=1)
        assert moved[0] == moved.max() > 0  # the dragged point moved most ...
        c = s.original.mean(axis=0)
        assert np.linalg.norm(s.current.polygon[0] - c) > np.linalg.norm(s.original[0] - c)  # ... outward
        assert s.current.info["new_vertices"] > 0
        status = b.eval("document.getElementById('status').textContent")
        assert status.startswith("updated:")
        bx, by = b.eval("(() => { const b = document.getElementById('save').getBoundingClientRect(); "
                        "return [b.x + b.width / 2, b.y + b.height / 2]; })()")
        b.click(bx, by)
        saved = b.wait_for("window.dde.saved", 120, "the save")
        shot = b.screenshot(tmp / "dde-edit.png")
    record_property("screenshot", str(shot))
    with capsys.disabled():  # in the test output, pass or fail
        print(f"\nscreenshot of the editor: {shot} (WebGL2 available: {gl})")
    from stages.extrapolate import load_polygon
    from stages.io import read_mesh
    uv, border, _ = load_polygon(saved["polygon"])
    assert np.array_equal(uv, s.current.polygon) and border == s.border
    V, F = read_mesh(saved["mesh"])[:2]
    assert np.array_equal(V, s.current.state.V) and np.array_equal(F, s.current.state.F)
    assert json.loads(open(saved["report"]).read())["status"] == "ok"
    assert shot.stat().st_size > 10_000
