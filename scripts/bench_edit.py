#!/usr/bin/env python3
"""Per-edit latency of the border editor (``dde-edit``, stages/edit.py).

    python scripts/bench_edit.py [--repeats R] [--out DIR]

For each scan, an :class:`stages.edit.EditSession` is started (the stages up to
extrapolate and the chart's parameterization, once; "startup"), then the edits a user
makes are timed, each ``--repeats`` times from the unedited state:

* ``drag out``: one border point dragged ``d`` mean edge lengths away from the surface,
  its neighbours following over 8 % of the border's length (the page's default reach,
  the same cosine falloff);
* ``drag in``: the same point dragged ``d`` mean edge lengths into the surface (a crop);
* ``offset +o`` / ``offset -o``: the whole border moved by ``o`` mean edge lengths
  outward, then (from there) back inward;
  (``d``, ``o``: 3 and 2 on the face, 1.5 and 1 on the demo's small hole rim);
* ``http round trip``: ``drag out`` sent through the server's ``POST /api/edit`` on the
  loopback, with the reply (the 3D mesh and both views) decoded: what the page waits for.

"edit" is the engine's time (:meth:`EditSession.edit`: steps 3 to 6 on the chart and the
merge); wall clock, median and maximum of the repeats, on a shared machine: reported,
never asserted.  Scans: ``data/bunny_5k_holes.ply`` (its largest hole's rim, loop 0,
made a border with ``extrapolate.borders=[0]``: the demo scan has no open border) and
``face_scan.off`` from the shared data folder (skipped with a note when absent).

Writes ``<out>/edit.json`` and ``<out>/edit.md``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
SHARED = Path(os.environ.get("DDE_SHARED_DATA", ROOT.parent / "shared" / "data"))

# (name, path, overrides, drag distance and offset distance in mean edge lengths): the
# demo's hole rim is 22 edges round, an offset of 2 edges would close it
SCANS = [("bunny_5k_holes.ply", ROOT / "data" / "bunny_5k_holes.ply", ["extrapolate.borders=[0]"], 1.5, 1.0),
         ("face_scan.off", SHARED / "face_scan.off", [], 3.0, 2.0)]


def drag(session, index: int, distance_mean_edges: float, reach: float = 0.08) -> np.ndarray:
    """The polygon after dragging point ``index`` by ``distance_mean_edges`` away from the
    surface (negative: into it), neighbours following with the page's cosine falloff
    over ``reach`` × the border's length (stages/edit_static/app.js, arcWeights)."""
    P = session.polygon.copy()
    n = P.shape[0]
    seg = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1)
    R = reach * seg.sum()
    fwd = np.r_[0.0, np.cumsum(np.roll(seg, -index))[:-1]]           # arc length to index+k
    bwd = np.r_[0.0, np.cumsum(np.roll(seg, -index)[::-1])[:-1]]     # arc length to index-k
    s = np.empty(n)
    k = np.arange(n)
    s[(index + k) % n] = fwd
    s[(index - k) % n] = np.minimum(s[(index - k) % n], bwd)  # the nearer way round
    w = np.where(s < R, 0.5 * (1 + np.cos(np.pi * np.minimum(s / R, 1.0))), 0.0)
    c = P.mean(axis=0)
    out = (P[index] - c) / np.linalg.norm(P[index] - c)
    if session.prepared_side() == "inner":  # a hole's rim: the surface is outside the polygon
        out = -out
    d = distance_mean_edges * session.base.mean_edge_length / session.scale
    return P + w[:, None] * (d * out)[None]


def bench(name: str, path: Path, overrides: list, repeats: int, dd: float, od: float) -> dict:
    from stages.api import compose_config
    from stages.edit import EditRefused, EditSession
    from stages.edit_server import EditServer

    over = [f"input={path}", "extrapolate=polygon", *overrides]
    t0 = time.perf_counter()
    s = EditSession(compose_config(over), over)
    rec = {"scan": name, "vertices": int(s.base.V.shape[0]), "faces": int(s.base.F.shape[0]),
           "border": s.border, "border_edges": int(s.original.shape[0]), "side": s.prepared_side(),
           "chart_faces": int(s.prepared["chart"].F.shape[0]), "startup_s": time.perf_counter() - t0,
           "edits": {}}
    i0 = 0
    rec.update({"drag_mean_edges": dd, "offset_mean_edges": od})
    cases = {f"drag out {dd:g}": lambda: s.edit(drag(s, i0, dd)), f"drag in {dd:g}": lambda: s.edit(drag(s, i0, -dd)),
             f"offset +{od:g}": lambda: s.offset(od)}
    def back():
        s.offset(od)
        return s.offset(-od)
    cases[f"offset -{od:g} (after +{od:g})"] = back
    for label, fn in cases.items():
        times, info = [], None
        for _ in range(repeats):  # each from the unedited state
            s.history, s.pos = s.history[:1], 0
            try:
                snap = fn()
            except EditRefused as exc:  # recorded: the page would show this and keep the state
                info = {"refused": exc.message}
                break
            times.append(snap.seconds)
            info = snap.info
        rec["edits"][label] = {"median_s": float(np.median(times)) if times else None,
                               "max_s": float(np.max(times)) if times else None, "info": info}
    srv = EditServer(s, ROOT / "outputs" / "bench_edit").start()
    try:
        times = []
        for _ in range(repeats):  # through HTTP, reply decoded
            s.history, s.pos = s.history[:1], 0
            body = json.dumps({"polygon": drag(s, i0, dd).tolist()}).encode()
            req = urllib.request.Request(srv.url + "api/edit", data=body, method="POST",
                                         headers={"Content-Type": "application/json"})
            t = time.perf_counter()
            with urllib.request.urlopen(req, timeout=300) as r:
                json.loads(r.read())
            times.append(time.perf_counter() - t)
        rec["edits"]["http round trip (drag out)"] = {"median_s": float(np.median(times)),
                                                      "max_s": float(np.max(times)), "info": None}
    finally:
        srv.stop()
    return rec


def main(argv=None) -> int:
    from stages.io import write_json, write_text
    from stages.pipeline import versions

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="runs of each edit (a count)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    a = ap.parse_args(argv)
    rows, notes = [], []
    for name, path, over, dd, od in SCANS:  # two scans
        if not path.exists():
            notes.append(f"{name}: not found at {path}, skipped")
            continue
        rows.append(bench(name, path, over, a.repeats, dd, od))
    lines = ["# Border editor: time per edit", "",
             f"`python scripts/bench_edit.py --repeats {a.repeats}`; wall clock, median (max) of "
             f"{a.repeats} runs, seconds.", "",
             "| scan | border | edit | time, s | new vertices | faces cropped |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| `{r['scan']}` ({r['vertices']} v) | {r['border']} ({r['border_edges']} edges, "
                     f"{r['side']}) | startup | {r['startup_s']:.2f} | | |")
        for label, e in r["edits"].items():
            info = e["info"] or {}
            if e["median_s"] is None:
                lines.append(f"| | | {label} | {info.get('refused')} | | |")
                continue
            lines.append(f"| | | {label} | {e['median_s']:.3f} ({e['max_s']:.3f}) | {info.get('new_vertices', '')} "
                         f"| {info.get('removed_faces', '')} |")
    lines += [""] + notes
    text = "\n".join(lines) + "\n"
    print(text)
    a.out.mkdir(parents=True, exist_ok=True)
    write_json(a.out / "edit.json", {"repeats": a.repeats, "scans": rows, "notes": notes, "versions": versions()})
    write_text(a.out / "edit.md", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
