#!/usr/bin/env python3
"""Virtual range scans of a complete mesh: realistic holes with an exact ground truth.

    python scripts/virtual_scan.py MESH [--views K] [--width PX] [--noise SIGMA_REL]
                                        [--mode subset|grid] [--out OUT.ply]

The complete mesh is rendered from ``K`` viewpoints with Open3D's ray caster
(:class:`open3d.t.geometry.RaycastingScene`, one ray per pixel of a pinhole camera made
by ``RaycastingScene.create_rays_pinhole``).  The viewpoints are spread evenly in
azimuth around the ``up`` axis at an elevation of ``elevation_deg`` (default 20°), all
looking at the bounding-box centre from ``distance`` × the half diagonal, so the parts
facing straight down, deep concavities and self-occluded regions are never seen.

Two output modes:

``subset`` (the default, the benchmark's mode)
    Every ray hit is mapped back to the ground-truth triangle it hit
    (``primitive_ids``).  A triangle is *seen* when at least one ray of some view hits
    it with an incidence angle below ``max_incidence_deg`` (default 80°: grazing hits
    are what a real scanner rejects).  The scan is the SUBSET of the ground-truth
    faces that were seen, so its holes are the realistic self-occlusion holes and
    ragged borders of a multi-view scan, and the ground truth of the holes is exactly
    the unseen faces.  Three clean-ups keep the scan a good hole-filling input (each
    only moves faces between the seen and the unseen set, so the ground truth stays
    the exact complement):

    * unseen components of fewer than ``min_hole_faces`` faces (faces missed between
      two rays, an artefact of the pixel grid, not of the visibility) are marked seen;
    * at a pinched vertex (two seen fans touching in one point) the unseen faces of
      its one-ring are marked seen, repeated until no vertex is pinched, so that
      every hole is one simple loop;
    * only the largest edge-connected component of seen faces is kept (floating
      fragments seen through gaps become part of the missing patch).

    A subset of an edge-manifold mesh is edge-manifold and oriented, and its vertices
    are ground-truth vertices, so without noise the scan lies exactly on the ground
    truth.  Optional Gaussian sensor noise (``noise_rel`` × the bbox diagonal) moves
    every kept vertex along the ray of the view that saw it best.

``grid``
    The paper's Figure 1 situation: every view's range image is triangulated (two
    triangles per 2x2 block of valid pixels), dropping triangles across a depth
    discontinuity (relative depth jump above ``jump_rel``) or too oblique to the ray
    (above ``max_incidence_deg``), with the noise added along the ray.  The views are
    returned as separate range meshes and, concatenated, as one mesh made of K
    overlapping sheets (no zippering: merging range images is a reconstruction
    problem of its own, outside this benchmark).
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


@dataclass
class View:
    eye: np.ndarray        # (3,) camera position
    center: np.ndarray     # (3,) looked-at point
    up: np.ndarray         # (3,)
    fov_deg: float
    width: int
    height: int


@dataclass
class VirtualScan:
    """A subset-mode scan: the seen faces of ``(full_V, full_F)`` with their ground truth."""

    V: np.ndarray              # (n, 3) scan vertices (noisy if noise_rel > 0), old order kept
    F: np.ndarray              # (m, 3) scan faces in V's numbering
    kept_vertex_ids: np.ndarray  # (n,) index of every scan vertex in full_V
    seen_faces: np.ndarray     # (M,) bool over full_F: the faces of the scan
    hit_faces: np.ndarray      # (M,) bool over full_F: hit by a good ray (before clean-up)
    holes: list                # boundary loops of (V, F), in V's numbering
    full_V: np.ndarray         # the complete ground-truth mesh
    full_F: np.ndarray
    gt_V: np.ndarray           # the missing patches (the unseen faces), compacted
    gt_F: np.ndarray
    views: list = field(default_factory=list)
    info: dict = field(default_factory=dict)


def _unit(x):
    x = np.asarray(x, dtype=np.float64)
    return x / np.linalg.norm(x)


def make_views(V, k: int = 3, *, up=(0.0, 1.0, 0.0), elevation_deg: float = 20.0, distance: float = 2.5,
               width: int = 512, height: int | None = None, azimuth0_deg: float = 0.0) -> list[View]:
    """``k`` cameras evenly spread in azimuth around ``up`` at ``elevation_deg``, looking at
    the bbox centre from ``distance`` half-diagonals, with a field of view that frames the
    bounding sphere."""
    V = np.asarray(V, dtype=np.float64)
    lo, hi = V.min(0), V.max(0)
    c = 0.5 * (lo + hi)
    R = 0.5 * float(np.linalg.norm(hi - lo))
    u = _unit(up)
    a = _unit(np.cross(u, [1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.cross(u, [0.0, 0.0, 1.0]))
    b = np.cross(u, a)
    fov = 2.0 * np.degrees(np.arcsin(min(1.0 / distance, 0.999))) * 1.05
    el = np.radians(elevation_deg)
    out = []
    for i in range(k):
        th = np.radians(azimuth0_deg) + 2.0 * np.pi * i / k
        d = np.cos(el) * (np.cos(th) * a + np.sin(th) * b) + np.sin(el) * u
        out.append(View(eye=c + distance * R * d, center=c, up=u, fov_deg=float(fov), width=int(width),
                        height=int(height or width)))
    return out


def _scene(V, F):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(V, dtype=np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(F, dtype=np.uint32)))
    return scene


def cast_view(scene, view: View) -> dict:
    """Cast the view's pinhole rays; returns numpy arrays (H, W[, 3]): ``origin``,
    ``direction`` (unit), ``t`` (distance along the unit ray, inf for a miss), ``prim``
    (hit triangle, -1 for a miss), ``uv`` (barycentric) and ``cos`` (|cos| of the
    incidence angle)."""
    import open3d as o3d

    T = o3d.core.Tensor
    rays = scene.create_rays_pinhole(view.fov_deg, T(view.center.astype(np.float32)),
                                     T(view.eye.astype(np.float32)), T(view.up.astype(np.float32)),
                                     view.width, view.height)
    r = rays.numpy().astype(np.float64)
    o, d = r[..., :3], r[..., 3:]
    dn = np.linalg.norm(d, axis=-1)
    ans = scene.cast_rays(rays)
    t = ans["t_hit"].numpy().astype(np.float64) * dn  # t_hit is in units of |d|
    prim = ans["primitive_ids"].numpy().astype(np.int64)
    miss = ~np.isfinite(t) | (prim == scene.INVALID_ID) | (prim < 0) | (prim > np.iinfo(np.int32).max)
    prim[miss] = -1
    t[miss] = np.inf
    d = d / dn[..., None]
    nrm = ans["primitive_normals"].numpy().astype(np.float64)
    cos = np.abs(np.einsum("hwc,hwc->hw", nrm, d)) / np.maximum(np.linalg.norm(nrm, axis=-1), 1e-300)
    cos[miss] = 0.0
    return {"origin": o, "direction": d, "t": t, "prim": prim, "uv": ans["primitive_uvs"].numpy(), "cos": cos}


# ---------------------------------------------------------------------------- subset mode
def _face_adjacency(F):
    """Pairs of edge-adjacent faces (f1, f2) of a manifold mesh."""
    from dde.topology import twins

    tw = twins(F)
    h = np.nonzero(tw >= 0)[0]
    return h // 3, tw[h] // 3


def _components(mask, f1, f2, m):
    """Edge-connected components of the faces in ``mask``: labels (-1 outside) and sizes."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    ok = mask[f1] & mask[f2]
    g = sp.coo_matrix((np.ones(int(ok.sum())), (f1[ok], f2[ok])), shape=(m, m))
    _, lab = connected_components(g, directed=False)
    sizes = np.bincount(lab[mask], minlength=int(lab.max()) + 1)  # 0 for a label outside the mask
    lab = np.where(mask, lab, -1)
    return lab, sizes


def _pinched_vertices(F, n):
    from dde.topology import vertex_fans

    if len(F) == 0:
        return np.zeros(0, dtype=np.int64)
    _, fan_vertex = vertex_fans(F, n)
    return np.nonzero(np.bincount(fan_vertex, minlength=n) > 1)[0]


def clean_seen(full_F, n_vertices, seen, *, min_hole_faces: int = 4, max_rounds: int = 50) -> tuple[np.ndarray, dict]:
    """The three clean-ups of the subset mode (see the module docstring); returns the new
    ``seen`` mask and counts."""
    from dde.topology import vertex_face_incidence

    m = full_F.shape[0]
    f1, f2 = _face_adjacency(full_F)
    VF = vertex_face_incidence(full_F, n_vertices).tocsr()
    seen = seen.copy()
    counts = {"small_unseen_closed_faces": 0, "pinch_fix_faces": 0, "fragment_faces_dropped": 0, "rounds": 0}
    for rnd in range(max_rounds):  # each round vectorized; seen grows except the fragment drop
        counts["rounds"] = rnd + 1
        changed = False
        lab, sizes = _components(~seen, f1, f2, m)
        small = (~seen) & (sizes[np.maximum(lab, 0)] < min_hole_faces)
        if small.any():
            seen |= small
            counts["small_unseen_closed_faces"] += int(small.sum())
            changed = True
        pv = _pinched_vertices(full_F[seen], n_vertices)
        if pv.size:
            ring = np.zeros(m, dtype=bool)
            ring[VF[pv].indices] = True
            add = ring & ~seen
            seen |= add
            counts["pinch_fix_faces"] += int(add.sum())
            changed = changed or bool(add.any())
        lab, sizes = _components(seen, f1, f2, m)
        if np.count_nonzero(sizes) > 1:
            drop = seen & (lab != int(np.argmax(sizes)))
            seen &= ~drop
            counts["fragment_faces_dropped"] += int(drop.sum())
            changed = True
        if not changed:
            break
    return seen, counts


def auto_width(V, F, rays_per_edge: float = 4.0) -> int:
    """Image width giving about ``rays_per_edge`` rays per mean edge length at the
    bbox centre (clipped to 256..2048 pixels)."""
    V = np.asarray(V, dtype=np.float64)
    e = np.linalg.norm(V[F] - V[np.roll(F, 1, axis=1)], axis=2).mean()
    R = 0.5 * float(np.linalg.norm(V.max(0) - V.min(0)))
    return int(np.clip(np.ceil(2.2 * R * rays_per_edge / e), 256, 2048))


def virtual_scan(V, F, views: int | list[View] = 3, *, width: int | None = None, max_incidence_deg: float = 80.0,
                 noise_rel: float = 0.0, seed: int = 0, min_hole_faces: int = 4, up=(0.0, 1.0, 0.0),
                 elevation_deg: float = 20.0, distance: float = 2.5) -> VirtualScan:
    """Subset-mode virtual scan of the complete edge-manifold mesh ``(V, F)`` (see the
    module docstring).  ``views`` is a count (see :func:`make_views`, with ``width``
    pixels, by default :func:`auto_width`) or a list."""
    from dde.topology import boundary_loops, edge_face_counts

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    ec = edge_face_counts(F)
    if ec["non_manifold_edges"] or ec["misoriented_edges"]:
        raise ValueError("the complete mesh must be edge-manifold and oriented (clean it first)")
    t0 = time.perf_counter()
    if isinstance(views, int):
        width = auto_width(V, F) if width is None else width
        views = make_views(V, views, width=width, up=up, elevation_deg=elevation_deg, distance=distance)
    scene = _scene(V, F)
    m = F.shape[0]
    cmin = np.cos(np.radians(max_incidence_deg))
    hit = np.zeros(m, dtype=bool)
    best_cos = np.zeros(V.shape[0])
    best_dir = np.zeros((V.shape[0], 3))
    rays_good = 0
    for view in views:  # one ray cast per view
        r = cast_view(scene, view)
        good = (r["prim"] >= 0) & (r["cos"] >= cmin)
        rays_good += int(good.sum())
        hit[r["prim"][good]] = True
        # the ray direction of the best view of every vertex of a hit face (for the noise)
        fc = np.zeros(m)
        np.maximum.at(fc, r["prim"][good], r["cos"][good])
        vv = F.reshape(-1)
        vc = np.repeat(fc, 3)
        better = vc > best_cos[vv]
        if better.any():
            dv = V[vv[better]] - view.eye
            dv /= np.linalg.norm(dv, axis=1, keepdims=True)
            best_cos[vv[better]] = vc[better]
            best_dir[vv[better]] = dv
    seen, counts = clean_seen(F, V.shape[0], hit, min_hole_faces=min_hole_faces)
    Fs = F[seen]
    used = np.unique(Fs)
    remap = -np.ones(V.shape[0], dtype=np.int64)
    remap[used] = np.arange(used.size)
    Vs = V[used].copy()
    if noise_rel > 0:
        diag = float(np.linalg.norm(V.max(0) - V.min(0)))
        rng = np.random.default_rng(seed)
        dirs = best_dir[used]
        nod = np.linalg.norm(dirs, axis=1) == 0  # a vertex only of faces added by the clean-up
        dirs[nod] = 0.0
        Vs += rng.normal(0.0, noise_rel * diag, size=used.size)[:, None] * dirs
    Fs = remap[Fs]
    holes = [L.vertices for L in boundary_loops(Fs, Vs.shape[0])]
    miss = ~seen
    gu = np.unique(F[miss])
    gmap = -np.ones(V.shape[0], dtype=np.int64)
    gmap[gu] = np.arange(gu.size)
    info = {"views": len(views), "width_px": views[0].width if views else 0, "rays_good": rays_good,
            "faces_hit": int(hit.sum()), "faces_seen": int(seen.sum()), "faces_missing": int(miss.sum()),
            "holes": len(holes), "hole_edges": sorted((int(h.size) for h in holes), reverse=True),
            "max_incidence_deg": max_incidence_deg, "noise_rel_diag": noise_rel, "cleanup": counts,
            "seconds": time.perf_counter() - t0}
    return VirtualScan(V=Vs, F=Fs, kept_vertex_ids=used, seen_faces=seen, hit_faces=hit, holes=holes,
                       full_V=V, full_F=F, gt_V=V[gu], gt_F=gmap[F[miss]], views=list(views), info=info)


# ---------------------------------------------------------------------------- grid mode
def range_grid_mesh(r: dict, *, jump_rel: float = 0.05, max_incidence_deg: float = 80.0,
                    noise: float = 0.0, rng=None):
    """Triangulate one cast view (:func:`cast_view`): two triangles per 2x2 block of valid
    pixels, dropping triangles with a relative depth jump above ``jump_rel`` or an
    incidence above ``max_incidence_deg``.  Returns ``(V, F)`` (compacted)."""
    t = r["t"].copy()
    H, W = t.shape
    valid = np.isfinite(t)
    if noise > 0:
        rng = np.random.default_rng(0) if rng is None else rng
        t[valid] += rng.normal(0.0, noise, size=int(valid.sum()))
    P = r["origin"] + np.where(valid, t, 0.0)[..., None] * r["direction"]
    idx = np.arange(H * W).reshape(H, W)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    Pf, tf, vf = P.reshape(-1, 3), t.reshape(-1), valid.reshape(-1)
    ok = vf[F].all(axis=1)
    F = F[ok]
    z = tf[F]
    ok = (z.max(1) - z.min(1)) <= jump_rel * z.min(1)
    F = F[ok]
    q = Pf[F]
    n = np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    ray = r["direction"].reshape(-1, 3)[F[:, 0]]
    cosv = np.einsum("ij,ij->i", n, ray)
    F = F[np.abs(cosv) >= np.cos(np.radians(max_incidence_deg))]
    cosv = cosv[np.abs(cosv) >= np.cos(np.radians(max_incidence_deg))]
    F[cosv > 0] = F[cosv > 0][:, [0, 2, 1]]  # face the camera
    used = np.unique(F)
    m = -np.ones(H * W, dtype=np.int64)
    m[used] = np.arange(used.size)
    return Pf[used], m[F]


def range_scan(V, F, views: int | list[View] = 3, *, width: int = 256, jump_rel: float = 0.05,
               max_incidence_deg: float = 80.0, noise_rel: float = 0.0, seed: int = 0, **view_kw):
    """Grid-mode scan: ``(per_view, (V, F))``, the list of range meshes and their
    concatenation (overlapping sheets, not zippered)."""
    V = np.asarray(V, dtype=np.float64)
    if isinstance(views, int):
        views = make_views(V, views, width=width, **view_kw)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    scene = _scene(V, F)
    rng = np.random.default_rng(seed)
    per = [range_grid_mesh(cast_view(scene, v), jump_rel=jump_rel, max_incidence_deg=max_incidence_deg,
                           noise=noise_rel * diag, rng=rng) for v in views]
    offs = np.cumsum([0] + [p[0].shape[0] for p in per])
    Vall = np.vstack([p[0] for p in per]) if per else np.zeros((0, 3))
    Fall = np.vstack([p[1] + o for p, o in zip(per, offs)]) if per else np.zeros((0, 3), np.int64)
    return per, (Vall, Fall)


# ---------------------------------------------------------------------------- CLI
def load_complete(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a mesh, weld its coincident border vertices (a binary STL read face by face is
    a soup of one-face pieces otherwise, and every view sees almost none of it as a
    surface: 12 of CGAL's ``pig.stl``'s 16,848 faces) and drop its unreferenced vertices
    (the vertex order is kept)."""
    from stages.cleanup import weld_duplicates
    from stages.io import read_mesh

    V, F, _, _ = read_mesh(path)
    V, F, _ = weld_duplicates(V, F)
    used = np.unique(F)
    m = -np.ones(V.shape[0], dtype=np.int64)
    m[used] = np.arange(used.size)
    return V[used], m[F]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="see the module docstring for the two modes")
    ap.add_argument("mesh", help="a complete mesh (PLY, OBJ, OFF)")
    ap.add_argument("--views", type=int, default=3, help="number of viewpoints (default 3)")
    ap.add_argument("--width", type=int, default=None,
                    help="image width = height in pixels (default: about 4 rays per mean edge; grid mode 256)")
    ap.add_argument("--elevation", type=float, default=20.0, help="camera elevation in degrees")
    ap.add_argument("--up", type=float, nargs=3, default=(0.0, 1.0, 0.0))
    ap.add_argument("--max-incidence", type=float, default=80.0, help="degrees")
    ap.add_argument("--noise", type=float, default=0.0, help="sensor noise sigma, fraction of the diagonal")
    ap.add_argument("--mode", choices=("subset", "grid"), default="subset")
    ap.add_argument("--out", type=Path, help="write the scan mesh here (and OUT stem + _gt.ply in subset mode)")
    a = ap.parse_args(argv)
    V, F = load_complete(a.mesh)
    if a.mode == "subset":
        s = virtual_scan(V, F, a.views, width=a.width, max_incidence_deg=a.max_incidence, noise_rel=a.noise,
                         up=a.up, elevation_deg=a.elevation)
        print({k: v for k, v in s.info.items()})
        if a.out:
            from stages.io import write_mesh
            write_mesh(a.out, s.V, s.F)
            gt = a.out.with_name(a.out.stem + "_gt" + a.out.suffix)
            if s.gt_F.shape[0]:
                write_mesh(gt, s.gt_V, s.gt_F)
            else:  # the views saw every face: no hole, nothing unseen to write
                print(f"every face was seen: the scan has no hole, and no {gt.name} is written")
    else:
        per, (Vs, Fs) = range_scan(V, F, a.views, width=a.width or 256, max_incidence_deg=a.max_incidence,
                                   noise_rel=a.noise, up=a.up, elevation_deg=a.elevation)
        print({"views": len(per), "faces_per_view": [int(p[1].shape[0]) for p in per]})
        if a.out:
            from stages.io import write_mesh
            write_mesh(a.out, Vs, Fs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
