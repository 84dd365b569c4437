"""``report.html``: one self-contained page per run, with its pictures embedded.

It opens offline (every image is a ``data:image/png;base64`` URI, no script, no style
sheet, no external reference) and renders headless (matplotlib's Agg backend).  It holds
the summary numbers, and for each filled hole (the first ``max_holes``) and each
extended border: the parameter-space plot of its local system (old triangles grey, new
ones blue, the rim red), the conformal distortion of the new triangles as a heat map in
parameter space, before/after renderings of the region, and the optimizer's energy
trace.  Each blend gets the plot of its common parameter space (the fragments' outlines,
the gap's triangles and outline) and the same region figures.  A smoothed zone gets
before/after renderings too.
"""
from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

from .io import write_text


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, bbox_inches="tight")
    import matplotlib.pyplot as plt
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _shade(V, F, light=(0.3, 0.5, 0.8)):
    q = V[F]
    n = np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    L = np.asarray(light) / np.linalg.norm(light)
    return np.clip(np.abs(n @ L), 0.15, 1.0)


def _render(ax, V, F, new_mask, title):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    s = _shade(V, F)
    col = np.c_[s, s, s, np.ones_like(s)]
    col[new_mask] = np.c_[0.35 * s[new_mask], 0.55 * s[new_mask], s[new_mask], np.ones(int(new_mask.sum()))]
    ax.add_collection3d(Poly3DCollection(V[F], facecolors=col, edgecolors=(0, 0, 0, 0.08), linewidths=0.2))
    lo, hi = V.min(0), V.max(0)
    c, r = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-12)
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_axis_off()
    ax.set_title(title, fontsize=9)


def _region_figs(V, local_faces, new_local, UV, distortion, trace, title):
    """Parameter space, distortion heat map, before/after and the energy trace of one
    filled hole or extended border.  ``local_faces`` (t, 3) into V, ``new_local`` a mask."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    imgs = []
    fig, axs = plt.subplots(1, 2, figsize=(8, 4))
    pc = PolyCollection(UV[local_faces], facecolors=np.where(new_local[:, None], [[0.55, 0.7, 1.0, 1]],
                                                             [[0.85, 0.85, 0.85, 1]]),
                        edgecolors=(0, 0, 0, 0.3), linewidths=0.3)
    axs[0].add_collection(pc)
    axs[0].autoscale()
    axs[0].set_aspect("equal")
    axs[0].set_title("parameter space (new: blue)", fontsize=9)
    d = np.where(np.isfinite(distortion), distortion, np.nan)
    pc2 = PolyCollection(UV[local_faces][new_local], array=np.clip(d, 1, 3), cmap="viridis",
                         edgecolors="none")
    pc2.set_clim(1.0, 3.0)
    axs[1].add_collection(pc2)
    axs[1].autoscale()
    axs[1].set_aspect("equal")
    fig.colorbar(pc2, ax=axs[1], shrink=0.8, label="σmax/σmin")
    axs[1].set_title("conformal distortion of the new faces", fontsize=9)
    fig.suptitle(title, fontsize=10)
    imgs.append(_png(fig))
    fig = plt.figure(figsize=(8, 4))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _render(ax, V, local_faces[~new_local], np.zeros(int((~new_local).sum()), dtype=bool), "before")
    ax = fig.add_subplot(1, 2, 2, projection="3d")
    _render(ax, V, local_faces, new_local, "after")
    imgs.append(_png(fig))
    if trace is not None and len(trace) > 1:
        fig, ax = plt.subplots(figsize=(4, 3))
        t = np.asarray(trace, dtype=np.float64)
        ax.semilogy(np.arange(t.size), np.maximum(t - t.min(), 1e-16 * max(abs(t.max()), 1)) + 1e-300, "o-")
        ax.set_xlabel("iteration")
        ax.set_ylabel("F - F_final")
        ax.set_title("MES energy", fontsize=9)
        imgs.append(_png(fig))
    return imgs


def write_report_html(out_dir: Path, state, report: dict, max_holes: int = 8) -> Path:
    from dde.metrics import conformal_distortion
    sections = []
    for n_done, (chart, hid, fill) in enumerate(state.fills):  # one section per filled hole (the first few)
        if n_done >= max_holes:
            break
        Vl = np.vstack([state.V[chart.vertices[fill.local_vertices]], fill.points])
        nold = fill.local_faces.shape[0] - fill.faces.shape[0]
        newm = np.arange(fill.local_faces.shape[0]) >= nold
        d = conformal_distortion(Vl, fill.local_uv, fill.local_faces)[newm]
        trace = fill.refinements[-1]["energy_trace"] if fill.refinements else fill.optimizer.energy_trace
        imgs = _region_figs(Vl, fill.local_faces, newm, fill.local_uv, d, trace,
                            f"hole {hid}: {fill.points.shape[0]} new vertices")
        sections.append((f"Hole {hid}", imgs))
    for bid, chart, ext in getattr(state, "extensions", [])[:max_holes]:  # one section per extended border
        Vc = getattr(ext, "chart_V", None)
        if Vc is None:
            continue
        Vl = np.vstack([Vc, ext.points])
        Fl = np.vstack([chart.F[~ext.removed_faces], ext.faces])
        newm = np.arange(Fl.shape[0]) >= int((~ext.removed_faces).sum())
        UVl = np.vstack([ext.chart_uv, ext.uv])
        d = conformal_distortion(Vl, UVl, Fl)[newm]
        trace = ext.optimizer.energy_trace if ext.optimizer is not None else None
        sections.append((f"Border {bid}", _region_figs(Vl, Fl, newm, UVl, d, trace,
                                                       f"border {bid}: {ext.points.shape[0]} new vertices")))
    for gi, res in enumerate(getattr(state, "blends", [])[:max_holes]):  # one section per blend
        sections.append((f"Blend {gi}: components {', '.join(map(str, res.components))}",
                         _blend_figs(state, res, conformal_distortion)))
    sm = report.get("smoothing")
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>dde-pipeline report</title></head><body>",
             f"<h1>dde-pipeline report: {html.escape(str(report.get('input', {}).get('path', '')))}</h1>",
             "<table border='1' cellpadding='4' cellspacing='0'>"]
    m = report.get("metrics", {})
    rows = [("status", report.get("status")),
            ("holes filled", f"{m.get('holes_filled')} of {m.get('holes_to_fill')}"),
            ("new faces: conformal distortion mean / max",
             f"{_g(m.get('conformal_distortion_new_faces', {}).get('mean'))} / "
             f"{_g(m.get('conformal_distortion_new_faces', {}).get('max'))}"),
            ("new faces: min angle (mean)", _g((m.get("new_triangle_min_angle_deg") or {}).get("mean"))),
            ("MES energy before / after", f"{_g(m.get('mes_energy', {}).get('before'))} / "
                                          f"{_g(m.get('mes_energy', {}).get('after'))}"),
            ("curvature energy ∫H² before / after", f"{_g((m.get('curvature_energy') or {}).get('before'))} / "
                                                    f"{_g((m.get('curvature_energy') or {}).get('after'))}"),
            ("distance to input: Hausdorff / RMS (× diagonal)",
             f"{_g((m.get('distance_to_input') or {}).get('hausdorff_rel_diag'))} / "
             f"{_g((m.get('distance_to_input') or {}).get('rms_rel_diag'))}"),
            ("self-intersections with new faces", (m.get("self_intersections") or {}).get("self_intersections")),
            ("output topology", _topology(m.get("topology") or {})),
            ("time (s)", _g(report.get("seconds_total")))]
    bl = report.get("blend") or {}
    if bl.get("mode", "none") != "none":
        rows.append(("blend: components before / after, new vertices",
                     f"{bl.get('components_before')} / {bl.get('components_after')}, {bl.get('new_vertices', 0)}"))
    if sm:
        rows.append(("smoothing: moved vertices, RMS to input (× diag), texture stretch mean",
                     f"{sm.get('moved_vertices')}, {_g(sm.get('distance_to_input', {}).get('rms_rel_diag'))}, "
                     f"{_g((sm.get('texture_stretch') or {}).get('mean'))}"))
    for k, v in rows:
        parts.append(f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>")
    parts.append("</table>")
    for title, imgs in sections:
        parts.append(f"<h2>{html.escape(title)}</h2>")
        parts += [f"<img src='{src}' alt='{html.escape(title)}'>" for src in imgs]
    if len(state.fills) > max_holes:
        parts.append(f"<p>{len(state.fills) - max_holes} more holes are in report.json.</p>")
    parts.append("</body></html>")
    return write_text(Path(out_dir) / "report.html", "\n".join(parts))


def _blend_figs(state, res, conformal_distortion, rings: int = 4) -> list:
    """The common parameter space of one blend (every fragment's outer outline in its own
    colour, the gap's new triangles blue, the gap outlines red), then the region figures
    of the faces within ``rings`` of the gap."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    from dde.topology import ring_faces

    UV, Fl = res.local_uv, res.local_faces
    nold = Fl.shape[0] - res.faces.shape[0]
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.add_collection(PolyCollection(UV[Fl[nold:]], facecolors=(0.55, 0.7, 1.0, 1), edgecolors=(0, 0, 0.5, 0.4),
                                     linewidths=0.3))
    for i, f in enumerate(res.fragments):  # a few fragments
        P = f.uv[np.r_[f.outer, f.outer[:1]]]
        ax.plot(P[:, 0], P[:, 1], lw=1.0, color=plt.cm.tab10(i % 10), label=f"component {f.component} ({f.parameterization})")
    for P in res.outline_uv:  # the gap outlines
        Q = np.vstack([P, P[:1]])
        ax.plot(Q[:, 0], Q[:, 1], lw=0.8, color=(0.85, 0.1, 0.1))
    ax.set_aspect("equal")
    ax.autoscale()
    ax.legend(fontsize=7, loc="best")
    ax.set_title("common parameter space: fragments' outlines, gap triangles (blue), gap outline (red)", fontsize=8)
    imgs = [_png(fig)]
    Vl = state.V[res.local_vertices]
    seeds = np.unique(Fl[nold:].reshape(-1))
    near = ring_faces(Fl, Vl.shape[0], seeds, rings)
    near[nold:] = True
    sub = Fl[near]
    newm = np.nonzero(near)[0] >= nold
    d = conformal_distortion(Vl, UV, sub)[newm]
    imgs += _region_figs(Vl, sub, newm, UV, d, res.optimizer.energy_trace,
                         f"blend: {res.points.shape[0]} new vertices")
    return imgs


def _topology(t: dict) -> str:
    return (f"{t.get('components')} component(s), {t.get('boundary_loops')} boundary loop(s), genus "
            f"{t.get('genus')}, edge-manifold: {t.get('edge_manifold')}, pinched vertices: {t.get('pinched_vertices')}")


def _g(x) -> str:
    if x is None:
        return "–"
    try:
        return f"{float(x):.4g}"
    except (TypeError, ValueError):
        return str(x)
