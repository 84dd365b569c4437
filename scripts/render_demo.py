#!/usr/bin/env python
"""Render a before/after picture of a DDE hole-filling run (for the README).

Example::

    dde-pipeline input=data/bunny_5k_holes.ply output_dir=/tmp/demo
    python scripts/render_demo.py --input data/bunny_5k_holes.ply \\
        --output /tmp/demo/bunny_5k_holes_dde.ply --png docs/demo.png

Panels (side by side, same camera):

1. the input mesh, with its boundary edges (the hole rims) drawn in red; the
   inside of the surface, seen through the holes, is drawn dark;
2. the repaired mesh, with the new faces in a distinct colour;
3. (unless ``--panels 2``) the repaired mesh with uniform shading, to show how
   the patches blend in.

The new faces are identified by index: the pipeline keeps the input's faces
first and appends the fill faces, so every face whose index is >= the number
of input faces is new (if the output has fewer faces, nothing is highlighted).

The camera is aimed at the centroid of the boundary-loop vertices.  Its
direction is chosen automatically: from the side the holes open to (for the
bunny: from below), tilted towards a side view, at the azimuth from which the
most of every hole rim is visible.  ``--elev`` / ``--azim`` override it.

Rendering is a small z-buffered rasteriser in numpy (flat Lambert shading by
face normal, 2x supersampling) shown with matplotlib's ``imshow`` on the Agg
backend.  Needs matplotlib (optional extra ``docs``) and open3d.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

BASE_RGB = np.array([0.80, 0.80, 0.82])  # original surface
NEW_RGB = np.array([0.15, 0.65, 0.95])  # new (fill) faces
BACK_RGB = np.array([0.35, 0.22, 0.22])  # back faces (inside, seen through holes)
BG_RGB = np.array([1.0, 1.0, 1.0])
EDGE_COLOUR = "#e01010"


# --------------------------------------------------------------------------- mesh


def read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(path))
    V = np.asarray(mesh.vertices, dtype=np.float64)
    F = np.asarray(mesh.triangles, dtype=np.int64)
    if len(V) == 0 or len(F) == 0:
        raise SystemExit(f"error: {path} has no vertices or no triangles")
    return V, F


def face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(length > 0, length, 1.0)


def boundary_edges(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edges used by exactly one face, and the index of that face."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    owner = np.tile(np.arange(len(F)), 3)
    key = np.sort(e, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    once = counts[inv.ravel()] == 1
    return e[once], owner[once]


# ------------------------------------------------------------------------ camera


def look_basis(direction: np.ndarray, up_hint: np.ndarray) -> np.ndarray:
    """Rows: right, up, forward (forward = viewing direction, camera -> target)."""
    f = direction / np.linalg.norm(direction)
    if abs(np.dot(f, up_hint)) > 0.99:  # looking straight along the up hint
        up_hint = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    r = np.cross(f, up_hint)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    return np.stack([r, u, f])


def hole_loops(edges: np.ndarray) -> np.ndarray:
    """Label of the boundary loop (connected component) of every boundary edge."""
    if len(edges) == 0:
        return np.zeros(0, dtype=np.int64)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    verts, inv = np.unique(edges, return_inverse=True)
    inv = inv.reshape(edges.shape)
    g = coo_matrix((np.ones(len(edges)), (inv[:, 0], inv[:, 1])), shape=(len(verts),) * 2)
    return connected_components(g, directed=False)[1][inv[:, 0]]


def auto_direction(V, F, bedges, bfaces, up, target, res=200):
    """Viewing direction (camera -> target) from which the holes are best seen.

    Candidates: the camera sits on the side the holes open to (below the
    horizon if the mean outward normal of the faces along the rims points
    down, above otherwise), 30/45/60/75 degrees from the horizon, at 12
    azimuths around the up axis.  Each candidate is rendered into a small
    z-buffer; it is ranked first by the number of hole rims that are at least
    half visible, then by how squarely the visible rims face the camera
    (visible fraction x cosine of the loop's mean normal, averaged over loops).

    Returns (direction, elevation, azimuth) in degrees.
    """
    if len(bedges) == 0:
        return direction_from_angles(-30.0, 0.0, up), -30.0, 0.0
    fn = face_normals(V, F)
    side = -1.0 if np.dot(fn[bfaces].sum(axis=0), up) <= 0 else 1.0
    loops = hole_loops(bedges)
    counts = np.bincount(loops)
    ln = np.stack([np.bincount(loops, fn[bfaces, k]) for k in range(3)], axis=1)
    ln /= np.maximum(np.linalg.norm(ln, axis=1, keepdims=True), 1e-12)
    best = None
    for elev in (30.0, 45.0, 60.0, 75.0):
        for azim in range(0, 360, 30):
            d = direction_from_angles(side * elev, azim, up)
            B = look_basis(d, up)
            view = View(B, target, fit_scale(V, B, target, res, res), res, res)
            vis = view.edge_visibility(V, F, bedges, bfaces, view.zbuffer(V, F)).mean(axis=1)
            frac = np.bincount(loops, vis) / counts
            facing = np.clip(-(ln @ d), 0.0, 1.0)
            key = (int((frac >= 0.5).sum()), float((frac * facing).mean()))
            if best is None or key > best[0]:
                best = (key, d, side * elev, float(azim))
    return best[1], best[2], best[3]


def direction_from_angles(elev_deg, azim_deg, up):
    """Camera at elevation/azimuth (degrees) around ``up``; returns camera -> target."""
    a = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    x = a - np.dot(a, up) * up
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    e, z = np.radians(elev_deg), np.radians(azim_deg)
    cam = np.cos(e) * (np.cos(z) * x + np.sin(z) * y) + np.sin(e) * up
    return -cam


# -------------------------------------------------------------------- rasteriser


def rasterize(P: np.ndarray, F: np.ndarray, width: int, height: int):
    """Z-buffer P (n, 3: pixel x, pixel y, depth) -> (face id image, depth image).

    Pixel (i, j) has its centre at (j + 0.5, i + 0.5); y grows downwards; empty
    pixels get face id -1 and depth +inf.  Vectorised: triangles are bucketed
    by bounding-box size, every (triangle, pixel) candidate is generated, and
    the nearest candidate per pixel wins.
    """
    T = P[F]  # (m, 3, 3)
    lo = np.floor(T[:, :, :2].min(axis=1) - 0.5).astype(np.int64) + 1
    hi = np.floor(T[:, :, :2].max(axis=1) - 0.5).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [width - 1, height - 1])
    size = (hi - lo + 1).max(axis=1)
    x0, y0, x1, y1, x2, y2 = (T[:, a, b] for a in range(3) for b in range(2))
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    ok = ((hi >= lo).all(axis=1)) & (np.abs(area) > 1e-12)
    pix, dep, face = [], [], []
    prev = 0
    for s in (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 2048, 4096):
        sel = np.flatnonzero(ok & (size > prev) & (size <= s))
        prev = s
        chunk = max(1, 4_000_000 // (s * s))
        off = np.arange(s)
        for c in range(0, len(sel), chunk):
            k = sel[c : c + chunk]
            X = lo[k, 0, None, None] + off[None, None, :]  # (n, 1, s)
            Y = lo[k, 1, None, None] + off[None, :, None]  # (n, s, 1)
            Xc, Yc = X + 0.5, Y + 0.5
            A = area[k, None, None]
            w0 = ((x1[k, None, None] - Xc) * (y2[k, None, None] - Yc)
                  - (x2[k, None, None] - Xc) * (y1[k, None, None] - Yc)) / A
            w1 = ((x2[k, None, None] - Xc) * (y0[k, None, None] - Yc)
                  - (x0[k, None, None] - Xc) * (y2[k, None, None] - Yc)) / A
            w2 = 1.0 - w0 - w1
            inside = ((w0 >= 0) & (w1 >= 0) & (w2 >= 0)
                      & (X <= hi[k, 0, None, None]) & (Y <= hi[k, 1, None, None]))
            if not inside.any():
                continue
            z = w0 * T[k, 0, 2, None, None] + w1 * T[k, 1, 2, None, None] + w2 * T[k, 2, 2, None, None]
            idx = np.broadcast_to(Y * width + X, inside.shape)
            pix.append(idx[inside])
            dep.append(z[inside])
            face.append(np.broadcast_to(k[:, None, None], inside.shape)[inside])
    zbuf = np.full(width * height, np.inf)
    fid = np.full(width * height, -1, dtype=np.int64)
    if pix:
        pix, dep, face = np.concatenate(pix), np.concatenate(dep), np.concatenate(face)
        order = np.lexsort((dep, pix))
        first = np.ones(len(order), dtype=bool)
        first[1:] = pix[order][1:] != pix[order][:-1]
        win = order[first]
        zbuf[pix[win]] = dep[win]
        fid[pix[win]] = face[win]
    return fid.reshape(height, width), zbuf.reshape(height, width)


def shade(V, F, basis, face_rgb):
    """Per-face RGB with flat Lambert shading; back faces get BACK_RGB."""
    n = face_normals(V, F)
    r, u, f = basis
    light = -f + 0.25 * u - 0.3 * r  # head light, a bit from the upper left
    light /= np.linalg.norm(light)
    front = (n @ -f) >= 0.0
    lam = np.abs(n @ light)
    intensity = 0.28 + 0.72 * lam
    rgb = face_rgb * intensity[:, None]
    back = BACK_RGB[None, :] * (0.5 + 0.5 * lam[:, None])
    rgb[~front] = back[~front]
    return np.clip(rgb, 0.0, 1.0)


class View:
    """Orthographic camera: basis rows (right, up, forward), a target point that
    maps to the image centre, and a scale in output pixels per model unit."""

    def __init__(self, basis, target, scale, width, height, ss=1):
        self.basis, self.target = basis, np.asarray(target, dtype=float)
        self.width, self.height, self.ss = width, height, ss
        self.scale = scale * ss  # super-sampled pixels per model unit

    def project(self, X: np.ndarray) -> np.ndarray:
        """Model points -> (super-sampled pixel x, pixel y, depth)."""
        c = (X - self.target) @ self.basis.T
        W, H = self.width * self.ss, self.height * self.ss
        return np.column_stack(
            [W / 2 + c[:, 0] * self.scale, H / 2 - c[:, 1] * self.scale, c[:, 2]]
        )

    def zbuffer(self, V, F):
        return rasterize(self.project(V), F, self.width * self.ss, self.height * self.ss)

    def render(self, V, F, face_rgb):
        """Shaded image (height, width, 3) plus the super-sampled (face id, depth)."""
        fid, zbuf = self.zbuffer(V, F)
        colours = shade(V, F, self.basis, face_rgb)
        img = np.where(fid[..., None] >= 0, colours[np.clip(fid, 0, None)], BG_RGB)
        s = self.ss
        img = img.reshape(self.height, s, self.width, s, 3).mean(axis=(1, 3))
        return img, (fid, zbuf)

    def edge_visibility(self, V, F, edges, owners, buffers, pieces=8):
        """Visibility (e, pieces) of the pieces of every boundary edge.

        Each piece is tested at its midpoint nudged a little into the edge's own
        face, so that the pixel it falls in shows that face when nothing is in
        front of it.
        """
        fid, zbuf = buffers
        t = (np.arange(pieces) + 0.5) / pieces
        A, B = V[edges[:, 0]], V[edges[:, 1]]
        C = V[F[owners]].mean(axis=1)
        pts = A[:, None] + (B - A)[:, None] * t[None, :, None]
        pts = pts + 0.2 * (C[:, None] - pts)
        P = self.project(pts.reshape(-1, 3)).reshape(len(edges), pieces, 3)
        H, W = zbuf.shape
        ix = np.clip(P[..., 0].astype(int), 0, W - 1)
        iy = np.clip(P[..., 1].astype(int), 0, H - 1)
        elen = np.linalg.norm(B - A, axis=1).mean()
        tol = 0.1 * elen + 2.0 / self.scale
        return (fid[iy, ix] == owners[:, None]) | (P[..., 2] <= zbuf[iy, ix] + tol)

    def segments(self, V, edges, vis):
        """Output-pixel line segments for the visible pieces of the edges."""
        pieces = vis.shape[1]
        t = np.arange(pieces + 1) / pieces
        A, B = V[edges[:, 0]], V[edges[:, 1]]
        pts = A[:, None] + (B - A)[:, None] * t[None, :, None]
        P = self.project(pts.reshape(-1, 3)).reshape(len(edges), pieces + 1, 3)[..., :2]
        return np.stack([P[:, :-1], P[:, 1:]], axis=2)[vis] / self.ss


def fit_scale(V, basis, target, width, height, margin=0.04):
    """Pixels per unit so that V, projected around target, fits width x height."""
    c = (V - target) @ basis.T
    half = np.maximum(np.abs(c[:, :2]).max(axis=0), 1e-9) * (1 + margin)
    return min(width / (2 * half[0]), height / (2 * half[1]))


# -------------------------------------------------------------------------- main


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        description="Render a before/after PNG of a DDE hole-filling run "
        "(input with red hole rims | repaired mesh with new faces highlighted).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--input", required=True, type=Path, help="input mesh (with holes)")
    p.add_argument("--output", required=True, type=Path, help="repaired mesh written by dde-pipeline")
    p.add_argument("--png", required=True, type=Path, help="PNG file to write")
    p.add_argument("--panels", type=int, choices=(2, 3), default=3,
                   help="2: before/after; 3: also the repaired mesh with uniform shading")
    p.add_argument("--size", type=int, nargs=2, default=(1200, 500), metavar=("W", "H"),
                   help="image size in pixels")
    p.add_argument("--up", type=float, nargs=3, default=(0.0, 1.0, 0.0), metavar=("X", "Y", "Z"),
                   help="up axis of the model")
    p.add_argument("--elev", type=float, default=None,
                   help="manual camera elevation in degrees (negative = from below); "
                   "use together with --azim")
    p.add_argument("--azim", type=float, default=None, help="manual camera azimuth in degrees")
    p.add_argument("--zoom", type=float, default=1.0,
                   help=">1 zooms in on the holes (1 = whole mesh fits the panel)")
    p.add_argument("--supersample", type=int, default=2, help="anti-aliasing factor")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    for path in (args.input, args.output):
        if not path.is_file():
            print(f"error: no such file: {path}", file=sys.stderr)
            return 2

    V_in, F_in = read_mesh(args.input)
    V_out, F_out = read_mesh(args.output)
    n_new = max(len(F_out) - len(F_in), 0)
    is_new = np.zeros(len(F_out), dtype=bool)
    if n_new:
        is_new[len(F_in):] = True

    bedges, bfaces = boundary_edges(F_in)
    up = np.asarray(args.up, dtype=float)
    up /= np.linalg.norm(up)

    # --- camera: aim at the centroid of the boundary-loop vertices
    if len(bedges):
        target_holes = V_in[np.unique(bedges)].mean(axis=0)
    else:
        target_holes = V_in.mean(axis=0)
    if args.elev is not None or args.azim is not None:
        elev, azim = args.elev or 0.0, args.azim or 0.0
        direction = direction_from_angles(elev, azim, up)
    else:
        direction, elev, azim = auto_direction(V_in, F_in, bedges, bfaces, up, target_holes)
    basis = look_basis(direction, up)

    # frame: the whole repaired mesh around the holes' centroid (--zoom > 1
    # magnifies around that centroid and crops the rest)
    w_px, h_px = args.size
    title_px = 40
    panel_w, panel_h = w_px // args.panels, h_px - title_px
    c = (V_out - target_holes) @ basis.T
    mid = (c[:, :2].min(axis=0) + c[:, :2].max(axis=0)) / 2
    zoom = max(args.zoom, 1.0)
    mid = mid / zoom  # zooming pulls the frame centre towards the holes
    target = target_holes + mid[0] * basis[0] + mid[1] * basis[1]
    scale = fit_scale(V_out, basis, target, panel_w, panel_h) * zoom
    view = View(basis, target, scale, panel_w, panel_h, args.supersample)

    # --- panels
    panels = []
    img_in, buffers = view.render(V_in, F_in, np.tile(BASE_RGB, (len(F_in), 1)))
    vis = view.edge_visibility(V_in, F_in, bedges, bfaces, buffers) if len(bedges) else None
    segs = view.segments(V_in, bedges, vis) if len(bedges) else None
    n_loops = len(np.unique(hole_loops(bedges)))
    where = "from below" if elev < 0 else "from above"
    panels.append((img_in, segs, f"Input (seen {where}): {n_loops} holes, rims in red"))

    rgb_out = np.tile(BASE_RGB, (len(F_out), 1))
    rgb_out[is_new] = NEW_RGB
    img_out, _ = view.render(V_out, F_out, rgb_out)
    remaining = len(boundary_edges(F_out)[0])
    title = f"DDE repaired: {n_new} new faces (blue)"
    if remaining:
        title += f", {remaining} boundary edges left"
    panels.append((img_out, None, title))

    if args.panels == 3:
        img_plain, _ = view.render(V_out, F_out, np.tile(BASE_RGB, (len(F_out), 1)))
        panels.append((img_plain, None, "DDE repaired: uniform shading"))

    fig = plt.figure(figsize=(w_px / 100, h_px / 100), dpi=100)
    for i, (img, segs, title) in enumerate(panels):
        ax = fig.add_axes([i / args.panels, 0.0, 1.0 / args.panels, panel_h / h_px])
        ax.imshow(img, interpolation="none", extent=(0, panel_w, panel_h, 0))
        if segs is not None and len(segs):
            ax.add_collection(LineCollection(segs, colors=EDGE_COLOUR, linewidths=1.6,
                                             capstyle="round"))
        ax.set_xlim(0, panel_w)
        ax.set_ylim(panel_h, 0)
        ax.set_axis_off()
        fig.text((i + 0.5) / args.panels, 1.0 - 20 / h_px, title, ha="center", va="center",
                 fontsize=11)

    args.png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.png, dpi=100, facecolor="white")
    plt.close(fig)
    _shrink_png(args.png)
    print(f"wrote {args.png} ({args.png.stat().st_size / 1024:.0f} KB): "
          f"{n_loops} holes, {len(bedges)} boundary edges, {n_new} new faces; "
          f"camera elev {elev:.0f} azim {azim:.0f} deg")
    return 0


def _shrink_png(path: Path) -> None:
    """Re-save as an adaptive-palette PNG when that is much smaller (needs Pillow)."""
    try:
        from PIL import Image
    except ImportError:
        return
    with Image.open(path) as im:
        small = im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    tmp = path.with_suffix(".tmp.png")
    small.save(tmp, optimize=True)
    if tmp.stat().st_size < 0.8 * path.stat().st_size:
        tmp.replace(path)
    else:
        tmp.unlink()


if __name__ == "__main__":
    sys.exit(main())
