"""Stage *metrics*: quality of the repair, recorded in the report.

* conformal distortion σ_max/σ_min of the map from parameter space to the output
  surface, over each filled region (the new faces and the old faces along the hole)
  and over the new faces only; and of every chart's LSCM map on the input;
* the §2.3 MES energy of the optimized region of every hole, before (the harmonic
  initial guess) and after the minimization, summed over holes;
* the minimum angle of the new triangles, in degrees;
* the topology of the output (components, boundary loops, genus, manifoldness).
"""
from __future__ import annotations

import numpy as np

from dde.metrics import conformal_distortion, summarize, triangle_min_angles
from dde.topology import topology_summary
from .state import MeshState


def run(state: MeshState, cfg) -> MeshState:
    dist_all, dist_new, dist_chart = [], [], []
    for chart in state.charts:  # LSCM quality of every chart, on the input geometry
        if chart.UV is not None:
            dist_chart.append(conformal_distortion(state.V[chart.vertices], chart.UV, chart.F))
    for chart, hid, fill in state.fills:  # one iteration per filled hole
        V = np.vstack([state.V[chart.vertices[fill.local_vertices]], fill.points])
        d = conformal_distortion(V, fill.local_uv, fill.local_faces)
        nold = fill.local_faces.shape[0] - fill.faces.shape[0]
        dist_all.append(d)
        dist_new.append(d[nold:])
    cat = lambda xs: np.concatenate(xs) if xs else np.zeros(0)
    new_F = state.F[state.new_faces] if state.new_faces is not None else np.zeros((0, 3), np.int64)
    e0 = sum(f.optimizer.energy_initial for _, _, f in state.fills)
    e1 = sum(f.energy_final for _, _, f in state.fills)
    topo = topology_summary(state.F, state.V.shape[0]).as_dict()
    state.report["metrics"] = {
        "conformal_distortion": summarize(cat(dist_all)),
        "conformal_distortion_new_faces": summarize(cat(dist_new)),
        "conformal_distortion_charts_lscm": summarize(cat(dist_chart)),
        "mes_energy": {"before": e0, "after": e1,
                       "note": "sum over holes of the §2.3 energy of the edges that touch new vertices; "
                               "before = harmonic initial guess"},
        "new_triangle_min_angle_deg": summarize(triangle_min_angles(state.V, new_F)) if new_F.size else None,
        "holes_filled": int(sum(L.filled for L in state.loops)),
        "holes_to_fill": int(sum(L.kind == "hole" for L in state.loops)),
        "topology": topo,
    }
    return state
