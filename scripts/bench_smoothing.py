#!/usr/bin/env python3
"""DDE smoothing (the low-pass filter that keeps the parameterization) against Taubin,
Laplacian and MeshLab filters, compared at equal noise reduction.

    python scripts/bench_smoothing.py [--meshes NAME ...] [--sigmas S ...] [--real NAME ...]
                                      [--attachments A ...] [--iterations K ...]
                                      [--target-fractions F ...] [--seed S] [--out DIR] [--no-png]

Protocol (the issue's "aim to be best on distortion at equal noise reduction"):

1. **Cases.**  (a) Clean real meshes of the shared data folder (default: the textured
   bunny ``bunny10k_textured.obj``, which has a real UV atlas, and ``kitten_genus1.off``,
   closed, genus 1), read and cleaned by the pipeline's own ``load`` and ``cleanup``
   stages (the bunny's seam vertices are welded there; its per-corner UVs follow the
   faces), get Gaussian noise along the area-weighted vertex normals, σ = ``--sigmas``
   (default 0.2 and 0.4) × the mean edge length ``h``, seeded.  The clean mesh is the
   ground truth.  (b) The real noise of ``rangemap_head_000.ply`` (one range map, nine
   parts, ragged borders; cleaned the same way), no ground truth.
2. **Methods and their strength sweeps** (weakest first).  DDE: the pipeline's stages
   ``cleanup, holes, smooth, metrics`` (``smooth=region smooth.region=all``, everything
   else default, ``smooth.attachment`` in ``--attachments``, largest = weakest), run on
   a :class:`~stages.state.MeshState` that carries the bunny's texture so that
   ``smooth.parameterization=auto`` can use it (``repair_arrays`` has no texture
   argument); holes are classified, never filled (no ``charts``/``dde``/``merge``).
   Open3D ``filter_smooth_taubin`` (λ 0.5, μ −0.53), ``filter_smooth_laplacian``
   (λ 0.5), ``filter_smooth_simple``; pymeshlab ``apply_coord_laplacian_smoothing``
   (cotangent weights, boundary smoothed), ``apply_coord_taubin_smoothing`` (λ 0.5,
   μ −0.53), ``apply_coord_two_steps_smoothing`` (normal threshold 60°) with
   ``stepsmoothnum`` = k, and ``apply_coord_hc_laplacian_smoothing`` applied k times;
   k in ``--iterations``.  Every filter keeps the vertex order (checked).
3. **Matching.**  The noise measure is the RMS distance of the output vertices to the
   clean surface (Open3D ``RaycastingScene.compute_distance``), in units of ``h``; on
   the range map (no ground truth) it is the roughness, the mean distance of every
   vertex to the least-squares plane of its 2-ring (``dde.smooth.noise_residuals``).
   The target is ``--target-fractions`` (default 0.5, and 0.75 as a second, milder
   point) × the noisy input's value, the same for every method; the first fraction is
   the primary one (full tables), the others are summarized.  At the first crossing
   of the target in a method's sweep (the noisy input is the strength-0 end of every
   curve), between the outputs ``Xa``, ``Xb`` of two successive settings, the blend
   ``(1 - t) Xa + t Xb`` whose noise measure equals the target is found (Brent on
   ``t``) and every metric is measured on that geometry.  Between the input and a
   one-step Laplacian filter the blend is exactly the step with λ scaled by ``t``;
   elsewhere it stands for a strength between the two settings.  A method whose sweep
   never reaches the target is "not reached" and is left out of the ranking.  Every
   setting's own metrics are in the curves tables and the JSON.
4. **Metrics** (of the output ``X`` against the noisy input ``V0``, same faces):
   *texture stretch*: per face ``max |log σ'/σ|`` of the map from the texture's
   per-corner UVs to 3D (``dde.smooth.texture_stretch(V0, X, None, F, corner_uv=uv)``;
   bunny only; faces degenerate in UV space skipped); *local stretch*: the same with
   every noisy triangle flattened isometrically as its own chart, so it is defined on
   every mesh; *conformal distortion*: per-face σ_max/σ_min of the affine map from the
   noisy triangle to the output one (``dde.metrics.conformal_distortion`` with those
   flattened charts).  This equals the conformal distortion of the output with respect
   to *any* parameterization that is conformal to the noisy input (the singular values
   of a composition with a similarity scale together), e.g. its LSCM up to LSCM's own
   residual; 1 = conformal.  *Volume change*: signed volume against the clean mesh's
   (the bunny is open at its base: a change of the cone volume to the origin, compare
   only); on the range map, the area change against the input.  *Feature loss*:
   maximum (and RMS) distance to the clean surface over the *sharp* vertices, the 10 %
   with the largest clean dihedral angle over their edges.  *Flipped faces*: faces whose
   normal turned by more than 90° from the clean (range map: input) face normal.
   *Time*: wall-clock of the smooth stage (DDE) or of the filter call(s) (peers), one
   run on a shared machine: reported, never asserted.

Target (the issue): DDE best on texture stretch and on conformal distortion at equal
noise reduction.  Printed per case and metric next to the best peer, "missed" plainly
when it is not; nothing here is tuned to DDE (default config except the swept
attachment).  A DDE run that raises is recorded with its traceback and the case counts
as missed.

Writes ``<out>/smoothing.md``, ``<out>/smoothing.json`` and ``<out>/smoothing.png``
(the noisiest textured case: clean / noisy / DDE / Open3D Taubin at the sweep settings
nearest to the primary matched point, a checker drawn with the texture's own UVs, and
their per-face texture stretch).  Exits with code 2 when the shared data folder
(``DDE_SHARED_DATA`` or ``../shared/data``) is missing.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import time
import traceback
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "tests"))
from stages.io import json_default  # noqa: E402

SHARED = Path(os.environ.get("DDE_SHARED_DATA", ROOT.parent / "shared" / "data"))  # as tests/conftest.py

# short name -> file in the shared data folder
MESHES = {"bunny10k_textured": "bunny10k_textured/bunny10k_textured.obj", "kitten": "kitten_genus1.off",
          "maxplanck": "maxplanck_closed.obj", "screwdriver": "screwdriver.ply",
          "rangemap_head": "rangemap_head_000.ply"}
DEFAULT_GT = ("bunny10k_textured", "kitten")
DEFAULT_REAL = ("rangemap_head",)
DEFAULT_SIGMAS = (0.2, 0.4)
DEFAULT_ATTACHMENTS = (10.0, 3.0, 1.0, 0.3, 0.1)  # weakest first (0.3: the config default)
DEFAULT_ATTACHMENTS_REAL = (1.0, 0.3, 0.1, 0.03, 0.01)  # the range map takes ~10 s a run
DEFAULT_ITERATIONS = (1, 2, 3, 5, 8, 12, 20, 30, 50)
SHARP_FRACTION = 0.10
CHECKER = 40  # tiles per unit of texture space in the picture
PEERS = {
    "o3d_taubin": "Open3D filter_smooth_taubin(number_of_iterations=k), lambda 0.5, mu -0.53",
    "o3d_laplacian": "Open3D filter_smooth_laplacian(number_of_iterations=k), lambda 0.5",
    "o3d_simple": "Open3D filter_smooth_simple(number_of_iterations=k)",
    "ml_laplacian": "pymeshlab apply_coord_laplacian_smoothing(stepsmoothnum=k), cotangent weights, boundary on",
    "ml_taubin": "pymeshlab apply_coord_taubin_smoothing(stepsmoothnum=k), lambda 0.5, mu -0.53",
    "ml_two_steps": "pymeshlab apply_coord_two_steps_smoothing(stepsmoothnum=k), normalthr 60, 20 normal / 20 fit steps",
    "ml_hc_laplacian": "pymeshlab apply_coord_hc_laplacian_smoothing, applied k times",
}
METRICS = ("measure", "rms_clean", "roughness", "tex_stretch_mean", "tex_stretch_p95", "local_stretch_mean",
           "local_stretch_p95", "conformal_mean", "conformal_p95", "volume_change", "area_change",
           "sharp_hausdorff", "sharp_rms", "flipped_faces", "displacement_rms")


# ---------------------------------------------------------------------------- geometry helpers
def mean_edge(V, F) -> float:
    return float(np.mean(np.linalg.norm(V[F] - V[F[:, [1, 2, 0]]], axis=2)))


def _diag(V) -> float:
    return float(np.linalg.norm(V.max(0) - V.min(0)))


def face_normals(V, F):
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def flat_uv(V, F) -> np.ndarray:
    """``(m, 3, 2)``: every triangle flattened isometrically into its own plane,
    counter-clockwise (a per-face chart of ``V``)."""
    q = V[F]
    e1 = q[:, 1] - q[:, 0]
    e2 = q[:, 2] - q[:, 0]
    l1 = np.maximum(np.linalg.norm(e1, axis=1), 1e-300)
    u = e1 / l1[:, None]
    n = np.cross(e1, e2)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    v = np.cross(n, u)
    out = np.zeros((F.shape[0], 3, 2))
    out[:, 1, 0] = l1
    out[:, 2, 0] = np.einsum("ij,ij->i", e2, u)
    out[:, 2, 1] = np.einsum("ij,ij->i", e2, v)
    return out


def vertex_sharpness(V, F) -> np.ndarray:
    """Largest dihedral angle (radians, between face normals) over the interior edges
    at every vertex."""
    n = V.shape[0]
    fn = face_normals(V, F)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    owner = np.tile(np.arange(F.shape[0]), 3)
    key = np.sort(e, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    k = key[order]
    same = np.all(k[1:] == k[:-1], axis=1)
    a, b = order[:-1][same], order[1:][same]  # the two half-edges of an interior edge
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", fn[owner[a]], fn[owner[b]]), -1.0, 1.0))
    out = np.zeros(n)
    np.maximum.at(out, key[a, 0], ang)
    np.maximum.at(out, key[a, 1], ang)
    return out


class SurfaceDistance:
    """Unsigned distance of points to a fixed triangle mesh (Open3D RaycastingScene)."""

    def __init__(self, V, F):
        import open3d as o3d
        self.o3d = o3d
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(V, np.float32)),
                                 o3d.core.Tensor(np.ascontiguousarray(F, np.uint32)))

    def __call__(self, P):
        t = self.o3d.core.Tensor(np.ascontiguousarray(P, np.float32))
        return self.scene.compute_distance(t).numpy().astype(np.float64)


# ---------------------------------------------------------------------------- cases
def load_clean(name: str, cfg0):
    """``(V, F, texture, path)`` of a mesh read and cleaned by the pipeline's stages."""
    from stages import cleanup, load
    p = SHARED / MESHES[name] if name in MESHES else (SHARED / name if (SHARED / name).exists() else Path(name))
    st = load.run(None, None, path=str(p))
    st = cleanup.run(st, cfg0.cleanup)
    return st.V.copy(), st.F.copy(), st.texture, p


def add_noise(V, F, sigma_edges: float, seed: int):
    from dde.geometry import vertex_normals
    h = mean_edge(V, F)
    rng = np.random.default_rng(seed)
    return V + (sigma_edges * h) * rng.standard_normal(V.shape[0])[:, None] * vertex_normals(V, F)


class Case:
    """One benchmark case: the input to smooth and what its outputs are measured against."""

    def __init__(self, label, mesh, V0, F, texture, clean=None, sigma=None, seed=None):
        from dde.smooth import noise_residuals, signed_volume
        from dde.geometry import face_areas
        self.label, self.mesh, self.V0, self.F, self.texture = label, mesh, V0, F, texture
        self.sigma, self.seed = sigma, seed
        self.clean = clean
        self.h = mean_edge(clean if clean is not None else V0, F)
        self.flat = flat_uv(V0, F)
        self.Fc = np.arange(3 * F.shape[0]).reshape(-1, 3)
        self.roughness0 = float(noise_residuals(V0, F).mean())
        self.area0 = float(face_areas(V0, F).sum())
        if clean is not None:
            self.dist = SurfaceDistance(clean, F)
            self.n_ref = face_normals(clean, F)
            self.vol_ref = signed_volume(clean, F)
            s = vertex_sharpness(clean, F)
            self.sharp = s >= np.quantile(s, 1.0 - SHARP_FRACTION)
            self.sharp_angle_deg = float(np.degrees(np.quantile(s, 1.0 - SHARP_FRACTION)))
        else:
            self.dist = None
            self.n_ref = face_normals(V0, F)
            self.vol_ref = signed_volume(V0, F)
            self.sharp = None
        self.input_metrics = self.measure(V0)
        self.target = None
        self.targets: dict = {}

    @property
    def ground_truth(self) -> bool:
        return self.clean is not None

    def measure_only(self, X) -> float:
        """The noise measure alone (for the matching): RMS to clean, else roughness, in h."""
        if self.dist is not None:
            return float(np.sqrt(np.mean(self.dist(X) ** 2))) / self.h
        from dde.smooth import noise_residuals
        return float(noise_residuals(X, self.F).mean()) / self.h

    def measure(self, X) -> dict:
        from dde.geometry import face_areas
        from dde.metrics import conformal_distortion
        from dde.smooth import noise_residuals, signed_volume, texture_stretch

        h = self.h
        out: dict = {}
        out["roughness"] = float(noise_residuals(X, self.F).mean()) / h
        out["displacement_rms"] = float(np.sqrt(np.mean(np.sum((X - self.V0) ** 2, axis=1)))) / h
        if self.dist is not None:
            d = self.dist(X)
            out["rms_clean"] = float(np.sqrt(np.mean(d ** 2))) / h
            out["sharp_hausdorff"] = float(d[self.sharp].max()) / h
            out["sharp_rms"] = float(np.sqrt(np.mean(d[self.sharp] ** 2))) / h
            out["measure"] = out["rms_clean"]
        else:
            out["measure"] = out["roughness"]
        if self.texture is not None:
            s = texture_stretch(self.V0, X, None, self.F, corner_uv=self.texture.uv)
            s = s[np.isfinite(s)]
            out["tex_stretch_mean"] = float(s.mean())
            out["tex_stretch_p95"] = float(np.percentile(s, 95))
        s = texture_stretch(self.V0, X, None, self.F, corner_uv=self.flat)
        s = s[np.isfinite(s)]
        out["local_stretch_mean"] = float(s.mean())
        out["local_stretch_p95"] = float(np.percentile(s, 95))
        c = conformal_distortion(X[self.F].reshape(-1, 3), self.flat.reshape(-1, 2), self.Fc)
        out["conformal_inf"] = int(np.sum(~np.isfinite(c)))
        c = c[np.isfinite(c)]
        out["conformal_mean"] = float(c.mean())
        out["conformal_p95"] = float(np.percentile(c, 95))
        out["conformal_median"] = float(np.median(c))
        vol = signed_volume(X, self.F)
        out["volume_change"] = float(vol / self.vol_ref - 1.0) if self.vol_ref else None
        out["area_change"] = float(face_areas(X, self.F).sum() / self.area0 - 1.0)
        out["flipped_faces"] = int(np.sum(np.einsum("ij,ij->i", face_normals(X, self.F), self.n_ref) < 0))
        return out

    def describe(self) -> dict:
        d = {"label": self.label, "mesh": self.mesh, "vertices": int(self.V0.shape[0]),
             "faces": int(self.F.shape[0]), "mean_edge": self.h, "diag": _diag(self.V0),
             "sigma_edges": self.sigma, "seed": self.seed, "ground_truth": self.ground_truth,
             "textured": self.texture is not None, "input": self.input_metrics, "target": self.target,
             "targets": {f"{k:g}": v for k, v in self.targets.items()},
             "measure": "rms_clean" if self.ground_truth else "roughness"}
        if self.sharp is not None:
            d.update({"sharp_vertices": int(self.sharp.sum()), "sharp_min_dihedral_deg": self.sharp_angle_deg})
        return d


# ---------------------------------------------------------------------------- methods
_CONFIGS: dict = {}


def _config(overrides: tuple):
    from conftest import compose
    if overrides not in _CONFIGS:
        cfg = compose(["input=bench_smoothing.ply"] + list(overrides))
        cfg.chain = ["cleanup", "holes", "smooth", "metrics"]  # smoothing only
        _CONFIGS[overrides] = cfg
    return _CONFIGS[overrides]


DDE_STAGES = ("cleanup", "holes", "smooth", "metrics")


def run_dde(case: Case, attachment: float, extra=()) -> dict:
    """The pipeline's stages on the noisy mesh (with the texture when there is one)."""
    from stages.pipeline import STAGES
    from stages.state import MeshState

    cfg = _config(("smooth=region", "smooth.region=all", f"smooth.attachment={attachment!r}",
                   "holes.fill_all=false") + tuple(extra))
    st = MeshState(path=Path(f"bench_smoothing/{case.label}"), V=case.V0.copy(), F=case.F.copy(),
                   texture=case.texture)
    ctx = {"input": case.label, "out_dir": None}
    res: dict = {"error": None}
    secs = {}
    stage = None
    try:
        for stage in cfg.chain:  # cleanup, holes, smooth, metrics
            t0 = time.perf_counter()
            st = STAGES[stage](st, cfg, ctx)
            secs[stage] = time.perf_counter() - t0
    except Exception as exc:  # a refusal (DDEError) or a bug: recorded all the same
        res.update({"error": f"{type(exc).__name__} in stage {stage}: {str(exc).splitlines()[0] if str(exc) else ''}",
                    "traceback": traceback.format_exc(), "seconds": time.perf_counter() - t0})
        return res
    res["seconds"] = secs["smooth"]
    res["stage_seconds"] = secs
    rep = st.report.get("smoothing", {})
    res["report"] = json.loads(json.dumps(rep, default=json_default))  # the stage's whole report
    # vertex order: cleanup must keep it (nothing to merge or drop in these inputs); else map back
    n = case.V0.shape[0]
    vmap = st.input_vertex_map
    if st.V.shape[0] == n and (vmap is None or np.array_equal(vmap, np.arange(n))):
        X = st.V
    elif vmap is not None and np.all(vmap >= 0):
        X = st.V[vmap]
        res["note"] = "cleanup renumbered the vertices; mapped back through input_vertex_map"
    else:
        res["error"] = f"cleanup removed {int(np.sum(vmap < 0)) if vmap is not None else '?'} vertices"
        return res
    res["faces_unchanged"] = bool(np.array_equal(st.F, case.F))
    res["X"] = np.asarray(X, np.float64)
    return res


def _o3d_mesh(V, F):
    import open3d as o3d
    return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.ascontiguousarray(V, np.float64)),
                                     o3d.utility.Vector3iVector(np.ascontiguousarray(F, np.int32)))


def run_peer(name: str, case: Case, k: int) -> dict:
    V0, F = case.V0, case.F
    res: dict = {"error": None}
    try:
        if name.startswith("o3d_"):
            m = _o3d_mesh(V0, F)
            fn = {"o3d_taubin": m.filter_smooth_taubin, "o3d_laplacian": m.filter_smooth_laplacian,
                  "o3d_simple": m.filter_smooth_simple}[name]
            t0 = time.perf_counter()
            out = fn(number_of_iterations=int(k))
            res["seconds"] = time.perf_counter() - t0
            X = np.asarray(out.vertices, np.float64)
            Fo = np.asarray(out.triangles, np.int64)
        else:
            import pymeshlab
            ms = pymeshlab.MeshSet()
            ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.ascontiguousarray(V0, np.float64),
                                       face_matrix=np.ascontiguousarray(F, np.int32)))
            t0 = time.perf_counter()
            if name == "ml_laplacian":
                ms.apply_coord_laplacian_smoothing(stepsmoothnum=int(k))
            elif name == "ml_taubin":
                ms.apply_coord_taubin_smoothing(stepsmoothnum=int(k))
            elif name == "ml_two_steps":
                ms.apply_coord_two_steps_smoothing(stepsmoothnum=int(k))
            elif name == "ml_hc_laplacian":
                for _ in range(int(k)):  # the filter has no iteration count
                    ms.apply_coord_hc_laplacian_smoothing()
            else:
                raise ValueError(f"unknown peer {name}")
            res["seconds"] = time.perf_counter() - t0
            X = np.asarray(ms.current_mesh().vertex_matrix(), np.float64)
            Fo = np.asarray(ms.current_mesh().face_matrix(), np.int64)
    except Exception as exc:
        res.update({"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()})
        return res
    if X.shape != V0.shape or not np.array_equal(Fo, F):
        res["error"] = f"the filter changed the mesh ({X.shape[0]} vertices, {Fo.shape[0]} faces)"
        return res
    if not np.all(np.isfinite(X)):
        res["error"] = "non-finite coordinates"
        return res
    res["X"] = X
    return res


def peers_available() -> dict:
    import importlib
    out = {}
    for module, prefix in (("open3d", "o3d_"), ("pymeshlab", "ml_")):  # the peers' two libraries
        try:
            importlib.import_module(module)
            why = None
        except ImportError as exc:
            why = f"{module}: {exc}"
        out.update({p: why for p in PEERS if p.startswith(prefix)})
    return out


# ---------------------------------------------------------------------------- matching
def match(case: "Case", curve: list, outputs: dict, method: str, target: float) -> dict:
    """A method's output at ``measure == target``, measured.

    ``curve``: the sweep, weakest first (the noisy input is its strength-0 end).  At the
    first crossing of the target, between the outputs ``Xa`` and ``Xb`` of two successive
    settings, the blend ``(1 - t) Xa + t Xb`` whose noise measure equals the target is
    found (Brent on ``t``) and every metric is measured on it.  Between the input and the
    weakest setting of a one-step Laplacian filter the blend is exactly that step with
    its λ scaled by ``t``; elsewhere it stands for a strength between the two settings."""
    from scipy.optimize import brentq

    pts = [(None, case.V0, case.input_metrics)] + [(c["setting"], outputs[(method, c["setting"])], c["metrics"])
                                                   for c in curve if c.get("metrics")]
    out: dict = {"reached": False}
    ok = pts[1:]
    if not ok:
        out["reason"] = "no successful run"
        return out
    near = min(ok, key=lambda p: abs(p[2]["measure"] - target))
    out["nearest"] = {"setting": near[0], "metrics": near[2]}
    for (s0, X0, m0), (s1, X1, m1) in zip(pts[:-1], pts[1:]):
        if m0["measure"] > target >= m1["measure"]:
            if m1["measure"] == target:
                t = 1.0
            else:
                t = brentq(lambda u: case.measure_only((1 - u) * X0 + u * X1) - target, 0.0, 1.0, xtol=1e-3)
            Xt = (1 - t) * X0 + t * X1
            mt = case.measure(Xt)
            sec = next((c.get("seconds") for c in curve if c["setting"] == s1), None)
            out.update({"reached": True, "between": [s0, s1], "t": float(t), "metrics": mt,
                        "seconds_stronger": sec})
            return out
    best = min(ok, key=lambda p: p[2]["measure"])
    out["reason"] = f"the sweep never reaches the target (best {best[2]['measure']:.3g} at {best[0]})"
    return out


# ---------------------------------------------------------------------------- the benchmark
def bench_case(case: Case, a, peer_names) -> dict:
    row = {"case": case.describe(), "methods": {}}
    t_case = time.perf_counter()
    outputs = {}
    sweeps = {"dde": list(a.attachments if case.ground_truth else a.attachments_real)}
    for p in peer_names:
        sweeps[p] = list(a.iterations)
    for m, settings in sweeps.items():  # one method at a time, its sweep weakest first
        curve = []
        for s in settings:
            r = run_dde(case, s, a.dde_overrides) if m == "dde" else run_peer(m, case, s)
            rec = {"setting": s, "error": r.get("error"), "seconds": r.get("seconds")}
            for k in ("report", "traceback", "note", "faces_unchanged", "stage_seconds"):
                if k in r:
                    rec[k] = r[k]
            if r.get("X") is not None:
                try:
                    rec["metrics"] = case.measure(r["X"])
                except Exception as exc:
                    rec["error"] = f"measure failed: {type(exc).__name__}: {exc}"
                    rec["traceback"] = traceback.format_exc()
                outputs[(m, s)] = r["X"]
            if m == "dde":
                mm = rec.get("metrics") or {}
                print(f"    dde attachment={s:<6g} {_num(mm.get('measure'))} t={_num(rec['seconds'], 2)}s "
                      f"{('ERROR ' + rec['error']) if rec['error'] else ''}", flush=True)
            curve.append(rec)
        at = {f"{f:g}": match(case, curve, outputs, m, v) for f, v in case.targets.items()}
        mt = at[f"{a.target_fractions[0]:g}"]
        row["methods"][m] = {"curve": curve, "matched": mt, "matched_at": at}
    row["seconds"] = time.perf_counter() - t_case
    return row, outputs


def _matched(r, frac=None) -> dict:
    return r["matched"] if frac is None else r["matched_at"][frac]


def rank(row, key: str, frac=None):
    """(DDE value, best peer, its value, DDE is best) at the matched point, lower is better
    (conformal: closer to 1)."""
    vals = {m: _matched(r, frac)["metrics"].get(key) for m, r in row["methods"].items()
            if _matched(r, frac).get("reached") and _matched(r, frac)["metrics"].get(key) is not None}
    if not vals:
        return None
    d = vals.pop("dde", None)
    if not vals:
        return d, None, None, d is not None
    bp = min(vals, key=lambda m: abs(vals[m] - 1.0) if key.startswith("conformal") else vals[m])
    bv = vals[bp]
    if d is None:
        return None, bp, bv, False
    better = (d - 1.0 <= bv - 1.0) if key.startswith("conformal") else d <= bv
    return d, bp, bv, bool(better)


TARGET_KEYS = {"tex_stretch_mean": "texture stretch (mean)", "local_stretch_mean": "local stretch (mean)",
               "conformal_mean": "conformal distortion (mean)"}


def targets(rows, fractions) -> list:
    """The issue's target per case, metric and matched point: DDE lowest among the
    methods that reach the point (a DDE that does not reach it misses)."""
    out = []
    for frac in fractions:
        fk = f"{frac:g}"
        for r in rows:
            c = r["case"]
            dm = r["methods"].get("dde", {}).get("matched_at", {}).get(fk, {})
            keys = (["tex_stretch_mean"] if c["textured"] else []) + ["local_stretch_mean", "conformal_mean"]
            for k in keys:
                t = (f"{c['label']}: DDE best on {TARGET_KEYS[k]} at {c['measure']} = {frac:.0%} of the input's "
                     f"({c['targets'][fk]:.3g} h)")
                rec = {"target": t, "met": False, "fraction": frac, "primary": frac == fractions[0],
                       "case": c["label"], "metric": k}
                rk = rank(r, k, fk)
                if not dm.get("reached"):
                    rec["measured"] = f"not measured: DDE {dm.get('reason') or 'did not run'}"
                elif rk is None or rk[0] is None:
                    rec["measured"] = "not measured"
                else:
                    d, bp, bv, ok = rk
                    rec.update({"measured": f"DDE {d:.4g}" + (f" vs best peer {bp} {bv:.4g}" if bp else
                                                             " (no peer reached the target)"),
                                "met": ok, "dde": d, "best_peer": bp, "best_peer_value": bv})
                out.append(rec)
    return out


# ---------------------------------------------------------------------------- picture
def render_png(path: Path, case: Case, outputs: dict, row: dict):
    """Top row: clean | noisy | DDE | Taubin with a checker of the texture's own UVs
    (plain grey without a texture), flat Lambert shading, at the sweep settings nearest
    to the matched point.  Bottom row: the sharp vertices' faces on the clean mesh, and
    the per-face texture (else local) stretch of DDE and of Taubin on one colour scale."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import render_demo as rd
    from dde.smooth import texture_stretch

    F = case.F
    uvc = case.texture.uv if case.texture is not None else case.flat
    top = [("clean (ground truth)", case.clean, None), (f"noisy input, σ = {case.sigma:g} h", case.V0, None)]
    for m, title in (("dde", "DDE smoothing"), ("o3d_taubin", "Open3D Taubin")):
        near = row["methods"].get(m, {}).get("matched", {}).get("nearest")
        if near is None or (m, near["setting"]) not in outputs:
            continue
        s = near["setting"]
        mm = near["metrics"]
        lab = f"attachment {s:g}" if m == "dde" else f"{s} iterations"
        key = "tex_stretch_mean" if "tex_stretch_mean" in mm else "local_stretch_mean"
        X = outputs[(m, s)]
        st = texture_stretch(case.V0, X, None, F, corner_uv=uvc)
        top.append((f"{title} ({lab})\nRMS to clean {mm['measure']:.3f} h, stretch {mm[key]:.3f}", X, st))
    up = np.array([0.0, 1.0, 0.0])
    basis = rd.look_basis(rd.direction_from_angles(15.0, 60.0, up), up)
    W, H, ss, T_PX = 400, 400, 2, 46
    target = case.clean.mean(axis=0)
    scale = rd.fit_scale(case.clean, basis, target, W, H, margin=0.06)
    view = rd.View(basis, target, scale, W, H, ss)
    n = len(top)
    fig = plt.figure(figsize=(W * n / 100, 2 * (H + T_PX) / 100), dpi=100)
    cmap = plt.get_cmap("magma")
    vmax = 0.6

    def draw(X, albedo_of, col, rowi, title):
        fid, _ = view.zbuffer(X, F)
        P = view.project(X)
        hit = fid >= 0
        yy, xx = np.nonzero(hit)
        f = fid[hit]
        Tq = P[F[f]][:, :, :2]
        px = np.c_[xx + 0.5, yy + 0.5]
        d1, d2, dp = Tq[:, 1] - Tq[:, 0], Tq[:, 2] - Tq[:, 0], px - Tq[:, 0]
        den = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
        den = np.where(np.abs(den) > 1e-12, den, 1e-12)
        b1 = (dp[:, 0] * d2[:, 1] - dp[:, 1] * d2[:, 0]) / den
        b2 = (d1[:, 0] * dp[:, 1] - d1[:, 1] * dp[:, 0]) / den
        B = np.c_[1 - b1 - b2, b1, b2]
        shade = rd.shade(X, F, basis, np.ones((F.shape[0], 3)))[f]
        img = np.ones((H * ss, W * ss, 3))
        img[hit] = np.clip(albedo_of(f, B) * shade, 0, 1)
        img = img.reshape(H, ss, W, ss, 3).mean(axis=(1, 3))
        y0 = (1 - rowi) * (H + T_PX) / (2 * (H + T_PX))
        ax = fig.add_axes([col / n, y0, 1.0 / n, H / (2 * (H + T_PX))])
        ax.imshow(img, interpolation="none")
        ax.set_axis_off()
        fig.text((col + 0.5) / n, y0 + (H + 0.5 * T_PX) / (2 * (H + T_PX)), title, ha="center", va="center",
                 fontsize=10)

    def checker(f, B):
        if case.texture is None:
            return np.tile(rd.BASE_RGB, (f.size, 1))
        uv = case.texture.uv[f]
        UV = np.einsum("pk,pkc->pc", B, uv)
        chk = ((np.floor(UV[:, 0] * CHECKER) + np.floor(UV[:, 1] * CHECKER)) % 2)[:, None]
        return np.where(chk > 0, np.array([[0.95, 0.78, 0.35]]), np.array([[0.30, 0.42, 0.75]]))

    for i, (title, X, _) in enumerate(top):
        draw(X, checker, i, 0, title + (" — texture checker" if i == 0 and case.texture is not None else ""))
    sharp_f = case.sharp[F].any(axis=1)
    draw(case.clean, lambda f, B: np.where(sharp_f[f][:, None], np.array([[0.85, 0.15, 0.1]]), rd.BASE_RGB[None]),
         0, 1, f"sharp vertices' faces (top {SHARP_FRACTION:.0%} dihedral):\nwhere feature loss is measured")
    what = "texture" if case.texture is not None else "local"
    for i, (title, X, st) in enumerate(top[2:], start=2):
        colours = cmap(np.clip(np.nan_to_num(st, nan=0.0) / vmax, 0, 1))[:, :3]
        draw(X, lambda f, B, c=colours: c[f], i, 1, f"{title.splitlines()[0]}: per-face {what} stretch")
    cax = fig.add_axes([1.0 / n + 0.15 / n, 0.22, 0.7 / n, 0.03])
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, vmax))
    cb = fig.colorbar(sm, cax=cax, orientation="horizontal")
    cb.set_label(f"{what} stretch  max |log σ'/σ|  (noisy → output)", fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, facecolor="white")
    plt.close(fig)
    try:
        rd._shrink_png(path)
    except Exception:
        pass


# ---------------------------------------------------------------------------- report
def _num(x, nd=3):
    if x is None:
        return "–"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return f"{x:.{nd}f}"


def _pct(x, nd=2):
    return "–" if x is None else f"{100 * x:+.{nd}f}%"


def _setting(m, s):
    if s is None:
        return "input"
    return f"{s:g}" if m == "dde" else str(s)


def _matched_cells(m, r, case) -> list:
    mt = r["matched"]
    if not mt.get("reached"):
        return None
    x = mt["metrics"]
    a, b = mt["between"]
    sett = f"{_setting(m, a)} → {_setting(m, b)} (t={mt['t']:.3f})"
    return [sett, x.get("measure"), x.get("roughness"), x.get("tex_stretch_mean"), x.get("tex_stretch_p95"),
            x.get("local_stretch_mean"), x.get("conformal_mean"), x.get("conformal_median"), x.get("conformal_p95"),
            x.get("volume_change") if case["ground_truth"] else x.get("area_change"),
            x.get("sharp_hausdorff"), x.get("flipped_faces"), mt.get("seconds_stronger")]


def markdown(rows, tg, meta) -> str:
    L = ["# DDE smoothing against Taubin, Laplacian and MeshLab filters, at equal noise reduction", "",
         f"Produced by `{meta['command']}` on {meta['platform']} ({meta['cpus']} CPUs), {meta['date']}, "
         f"in {meta['seconds_total']:.0f} s.", "",
         f"Code measured: git `{meta['code']['head']}`"
         + (f", working tree **not clean** ({', '.join(meta['code']['dirty'])})" if meta['code']['dirty'] else "")
         + "; sha256 " + ", ".join(f"`{k}` {v[:12]}" for k, v in meta["code"]["sha256"].items()) + ".", "",
         "Protocol (see the script's docstring): clean real meshes get Gaussian noise along the vertex normals "
         "(σ in mean edge lengths h, seeded); every method sweeps its strength; the noise measure is the RMS "
         "distance of the output vertices to the clean surface (on the range map, without ground truth: the "
         "roughness, mean distance to the 2-ring least-squares plane), in h. The common target is "
         f"{meta['target_fraction']:.0%} of the noisy input's value (also "
         + ", ".join(f"{f:.0%}" for f in meta["target_fractions"][1:]) + ", summarized in the ranking), the "
         "same for every method. At the first crossing of the target in a method's sweep (the noisy input is the "
         "strength-0 end), the blend (1 − t)·Xa + t·Xb of the two bracketing outputs whose noise measure equals "
         "the target is found and measured (between the input and a one-step Laplacian filter: exactly that step "
         "with λ scaled by t; elsewhere a strength between two settings). DDE: the pipeline's `cleanup, holes, smooth, metrics` stages with "
         "`smooth=region smooth.region=all`, default config, `smooth.attachment` swept"
         + (f", extra overrides `{' '.join(meta['dde_overrides'])}`" if meta["dde_overrides"] else "") + ".", "",
         "Metrics against the noisy input (same faces): **tex. stretch** per-face max |log σ'/σ| of the UV→3D "
         "map with the bunny's own per-corner UVs (`dde.smooth.texture_stretch`); **local stretch** the same "
         "with each noisy triangle as its own isometric chart; **conformal** per-face σmax/σmin of the map "
         "noisy triangle → output triangle, which is the conformal distortion w.r.t. any parameterization "
         "conformal to the noisy input (e.g. its LSCM); **vol. change** signed volume vs the clean mesh (the "
         "bunny is open at its base: compare only; range map: area change vs the input); **sharp Hausdorff** "
         f"max distance to the clean surface over the {SHARP_FRACTION:.0%} of vertices with the largest clean "
         "dihedral angle; **flipped** faces turned > 90° from the clean (range map: input) normals; **time** of "
         "the smooth stage / the filter call, of the stronger of the two settings bracketing the target (one run, shared machine). "
         "Lower is better everywhere (conformal: closer to 1).", "",
         "## Cases", "",
         "| case | V / F | h | σ / h | sharp vertices (dihedral ≥) | input measure / h | target / h | "
         "input roughness / h | input conformal mean |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c = r["case"]
        sh = (f"{c['sharp_vertices']} (≥ {c['sharp_min_dihedral_deg']:.1f}°)" if c.get("sharp_vertices") else "–")
        L.append(f"| {c['label']} | {c['vertices']:,} / {c['faces']:,} | {c['mean_edge']:.4g} | "
                 f"{_num(c['sigma_edges'], 2) if c['sigma_edges'] is not None else 'real noise'} | {sh} | "
                 f"{c['input']['measure']:.4f} ({c['measure']}) | {c['target']:.4f} | {c['input']['roughness']:.4f} | "
                 f"{c['input']['conformal_mean']:.3f} |")
    L += ["", f"## At matched noise reduction ({meta['target_fraction']:.0%} of the input's)", ""]
    for r in rows:
        c = r["case"]
        L += [f"### {c['label']} (target {c['measure']} = {c['target']:.4f} h)", "",
              "| method | between settings (blend t) | measure / h | roughness / h | tex. stretch mean | tex. stretch p95 | "
              "local stretch mean | conformal mean | conformal median | conformal p95 | "
              + ("vol. change" if c["ground_truth"] else "area change") + " | sharp Hausdorff / h | flipped | "
              "time (s) | status |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        best = {}
        for k in ("tex_stretch_mean", "local_stretch_mean", "conformal_mean"):
            vals = {m: rr["matched"]["metrics"].get(k) for m, rr in r["methods"].items()
                    if rr["matched"].get("reached") and rr["matched"]["metrics"].get(k) is not None}
            if vals:
                best[k] = min(vals, key=vals.get)
        for m, rr in r["methods"].items():
            cells = _matched_cells(m, rr, c)
            errs = [x["error"] for x in rr["curve"] if x.get("error")]
            status = ("ok" if not errs else f"**{len(errs)} of {len(rr['curve'])} runs failed**: "
                      + errs[0].replace("|", "/"))
            if cells is None:
                L.append(f"| {m} | not reached: {rr['matched'].get('reason', '').replace('|', '/')} | "
                         + " | ".join(["–"] * 12) + f" | {status} |")
                continue
            fmt = [cells[0], _num(cells[1], 4), _num(cells[2], 4),
                   _b(_num(cells[3], 4), best.get("tex_stretch_mean") == m), _num(cells[4], 4),
                   _b(_num(cells[5], 4), best.get("local_stretch_mean") == m),
                   _b(_num(cells[6], 4), best.get("conformal_mean") == m), _num(cells[7], 4), _num(cells[8], 4),
                   _pct(cells[9]), _num(cells[10], 3), _num(cells[11]), _num(cells[12], 3)]
            L.append(f"| {m} | " + " | ".join(fmt) + f" | {status} |")
        L.append("")
    L += ["Bold: the lowest at the matched point. Time: the run of the stronger of the two bracketing settings "
          "(DDE: the smooth stage; peers: the filter call).", ""]
    L += ["## Ranking at every matched point", "",
          "Rank of DDE among the methods that reach the point (1 = lowest), its value and the best one's.", "",
          "| case | target | methods reaching it | " + " | ".join(TARGET_KEYS.values()) + " |",
          "|---|---|---|" + "---|" * len(TARGET_KEYS)]
    for frac in meta["target_fractions"]:
        fk = f"{frac:g}"
        for r in rows:
            c = r["case"]
            reach = [m for m, rr in r["methods"].items() if rr["matched_at"][fk].get("reached")]
            cells = []
            for k in TARGET_KEYS:
                vals = {m: r["methods"][m]["matched_at"][fk]["metrics"].get(k) for m in reach}
                vals = {m: v for m, v in vals.items() if v is not None}
                if not vals:
                    cells.append("–")
                    continue
                order = sorted(vals, key=vals.get)
                bm = order[0]
                if "dde" in vals:
                    cells.append(f"{order.index('dde') + 1} of {len(order)}: DDE {vals['dde']:.4g}; best {bm} {vals[bm]:.4g}")
                else:
                    cells.append(f"DDE not reached; best {bm} {vals[bm]:.4g}")
            L.append(f"| {c['label']} | {frac:.0%} ({c['targets'][fk]:.4f} h) | {len(reach)} of {len(r['methods'])} | "
                     + " | ".join(cells) + " |")
    L += ["", "## Targets", "", "The issue: \"Aim to be best on distortion at equal noise reduction.\" Primary "
          f"matched point: {meta['target_fractions'][0]:.0%} of the input's noise measure.", "",
          "| target | measured | met |", "|---|---|---|"]
    L += [f"| {'' if t['primary'] else '(secondary) '}{t['target']} | {t['measured']} | "
          f"{'yes' if t['met'] else '**no (missed)**'} |" for t in tg]
    L += ["", "## Observations (computed)", ""]
    for r in rows:
        c = r["case"]
        cur = [x for x in r["methods"].get("dde", {}).get("curve", []) if x.get("metrics")]
        if not cur:
            L.append(f"- {c['label']}: no successful DDE run.")
            continue
        best = min(cur, key=lambda x: x["metrics"]["measure"])
        weaker = [x for x in cur if x["setting"] < best["setting"]]
        line = (f"- {c['label']}: DDE's {c['measure']} is lowest, {best['metrics']['measure']:.4f} h "
                f"({best['metrics']['measure'] / c['input']['measure']:.0%} of the input's), at attachment "
                f"{best['setting']:g}")
        if weaker:
            w = min(weaker, key=lambda x: x["setting"])
            line += (f"; smaller attachments move away again (at {w['setting']:g}: {w['metrics']['measure']:.4f} h, "
                     + ("volume" if c["ground_truth"] else "area") + " change "
                     + _pct(w['metrics']['volume_change' if c['ground_truth'] else 'area_change']) + ")")
        d = next((x for x in cur if abs(x["setting"] - 0.3) < 1e-12), None)
        if d is not None:
            line += f"; at the config default 0.3: {d['metrics']['measure']:.4f} h"
        dt = [x["seconds"] for x in cur if x.get("seconds") is not None]
        pt = [x["seconds"] for m, rr in r["methods"].items() if m != "dde" for x in rr["curve"]
              if x.get("seconds") is not None]
        if dt and pt:
            line += f". DDE smooth stage {np.median(dt):.2f} s (median of the sweep) vs {np.median(pt) * 1e3:.1f} ms for the filters"
        miss = [m for m, rr in r["methods"].items() if not rr["matched"].get("reached")]
        if miss:
            line += f". Not reaching the primary target: {', '.join(miss)}"
        L.append(line + ".")
    L += ["", "## DDE runs (every setting)", "",
          "| case | attachment | measure / h | tex. stretch | local stretch | conformal | vol./area change | "
          "patches or charts (sweeps or patching) | "
          "parameterization | patch failures | collapsed faces | guard rounds | optimizer iterations | "
          "smooth stage (s) | status |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        for x in r["methods"].get("dde", {}).get("curve", []):
            rep = x.get("report") or {}
            mm = x.get("metrics") or {}
            pf = rep.get("patch_failures") or []
            L.append(f"| {r['case']['label']} | {x['setting']:g} | {_num(mm.get('measure'), 4)} | "
                     f"{_num(mm.get('tex_stretch_mean'), 4)} | {_num(mm.get('local_stretch_mean'), 4)} | "
                     f"{_num(mm.get('conformal_mean'), 4)} | "
                     f"{_pct(mm.get('volume_change') if r['case']['ground_truth'] else mm.get('area_change'))} | "
                     f"{rep.get('patches', rep.get('charts', '–'))} "
                     f"({rep.get('sweeps', rep.get('patching', '–'))}) | "
                     f"{', '.join(rep.get('parameterization') or []) or '–'} | "
                     f"{len(pf)}{(': ' + pf[0].replace('|', '/')) if pf else ''} | {rep.get('collapsed_faces', '–')} | "
                     f"{rep.get('guard_rounds', '–')} | {rep.get('optimizer_iterations', '–')} | "
                     f"{_num(x.get('seconds'), 2)} | {('**failed**: ' + x['error'].replace('|', '/')) if x.get('error') else 'ok'} |")
    L += ["", "## Curves (every method and setting)", ""]
    for r in rows:
        c = r["case"]
        L += [f"<details><summary>{c['label']}</summary>", "",
              "| method | setting | measure / h | tex. stretch | local stretch | conformal | vol./area change | "
              "sharp Hausdorff / h | flipped | time (s) |", "|---|---|---|---|---|---|---|---|---|---|"]
        im = c["input"]
        L.append(f"| input | – | {_num(im['measure'], 4)} | {_num(im.get('tex_stretch_mean'), 4)} | "
                 f"{_num(im['local_stretch_mean'], 4)} | {_num(im['conformal_mean'], 4)} | – | "
                 f"{_num(im.get('sharp_hausdorff'), 3)} | {im['flipped_faces']} | – |")
        for m, rr in r["methods"].items():
            for x in rr["curve"]:
                mm = x.get("metrics") or {}
                vc = mm.get("volume_change") if c["ground_truth"] else mm.get("area_change")
                L.append(f"| {m} | {_setting(m, x['setting'])} | {_num(mm.get('measure'), 4)} | "
                         f"{_num(mm.get('tex_stretch_mean'), 4)} | {_num(mm.get('local_stretch_mean'), 4)} | "
                         f"{_num(mm.get('conformal_mean'), 4)} | {_pct(vc)} | {_num(mm.get('sharp_hausdorff'), 3)} | "
                         f"{mm.get('flipped_faces', '–')} | {_num(x.get('seconds'), 3)} |"
                         + (f" **{x['error']}**" if x.get("error") else ""))
        L += ["", "</details>", ""]
    fails = [(r["case"]["label"], x) for r in rows for x in r["methods"].get("dde", {}).get("curve", [])
             if x.get("error")]
    if fails:
        L += ["## DDE failures", ""]
        for lab, x in fails:
            L += [f"- {lab}, attachment {x['setting']:g}: {x['error']}", "", "```", x.get("traceback", "").rstrip(),
                  "```", ""]
    L += ["## Methods", "", "- `dde`: stages/smooth.py via the pipeline stages, default `configs/smooth/region.yaml`, "
          "`smooth.attachment` swept"]
    L += [f"- `{k}`: {v}" for k, v in PEERS.items() if k in meta["peers"]]
    if meta.get("skipped_peers"):
        L += ["", "Peers skipped: " + "; ".join(f"`{k}`: {v}" for k, v in meta["skipped_peers"].items())]
    if meta.get("png"):
        L += ["", f"![before/after]({meta['png']})", "",
              f"Picture: {meta.get('png_case')}: clean / noisy / DDE / Open3D Taubin at the sweep settings nearest "
              "to the primary matched point (real outputs, not blends), a checker drawn with the texture's own "
              "per-corner UVs, flat shading; bottom row: the faces of the sharp vertices (where feature loss is "
              "measured) and the per-face texture stretch of DDE and Taubin on one colour scale."]
    L += ["", "## Versions", "", "| package | version |", "|---|---|"]
    L += [f"| {k} | {v} |" for k, v in meta["versions"].items()]
    return "\n".join(L) + "\n"


def _b(s, on):
    return f"**{s}**" if on else s


def _versions() -> dict:
    from stages.pipeline import versions
    vers = versions(("dde-pipeline", "numpy", "scipy", "open3d",
                     "pymeshlab", "libigl", "cholespy", "hydra-core", "matplotlib"), with_platform=False)
    return vers


def _code_state() -> dict:
    files = ["stages/smooth.py", "dde/smooth.py", "configs/smooth/region.yaml"]
    out = {"sha256": {f: hashlib.sha256((ROOT / f).read_bytes()).hexdigest() for f in files if (ROOT / f).exists()}}
    try:
        out["head"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                     text=True, timeout=10).stdout.strip()
        st = subprocess.run(["git", "status", "--porcelain", "--", "dde", "stages", "configs"], cwd=ROOT,
                            capture_output=True, text=True, timeout=10).stdout
        out["dirty"] = [ln[3:] for ln in st.splitlines() if ln.strip()]
    except Exception:
        out.update({"head": "?", "dirty": []})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--meshes", nargs="*", default=list(DEFAULT_GT),
                    help=f"clean meshes to add noise to (short names: {', '.join(MESHES)}; or files of the shared folder)")
    ap.add_argument("--sigmas", nargs="+", type=float, default=list(DEFAULT_SIGMAS),
                    help="noise levels, in mean edge lengths")
    ap.add_argument("--real", nargs="*", default=list(DEFAULT_REAL), help="meshes with real noise (no ground truth)")
    ap.add_argument("--attachments", nargs="+", type=float, default=list(DEFAULT_ATTACHMENTS),
                    help="DDE smooth.attachment sweep, weakest (largest) first")
    ap.add_argument("--attachments-real", nargs="+", type=float, default=list(DEFAULT_ATTACHMENTS_REAL),
                    help="DDE sweep on the real-noise meshes")
    ap.add_argument("--iterations", nargs="+", type=int, default=list(DEFAULT_ITERATIONS),
                    help="iteration / step counts of the peer filters")
    ap.add_argument("--peers", nargs="*", default=list(PEERS), help=f"peers ({', '.join(PEERS)})")
    ap.add_argument("--target-fractions", nargs="+", type=float, default=[0.5, 0.75],
                    help="matched noise measures, as fractions of the noisy input's (the first is the primary one)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the noise (case i uses seed + i)")
    ap.add_argument("--dde-overrides", nargs="*", default=[], help="extra pipeline overrides for DDE")
    ap.add_argument("--no-png", action="store_true", help="do not render benchmarks/smoothing.png")
    ap.add_argument("--out", default=str(ROOT / "benchmarks"))
    a = ap.parse_args(argv)
    a.attachments = sorted(a.attachments, reverse=True)
    a.attachments_real = sorted(a.attachments_real, reverse=True)
    a.iterations = sorted(a.iterations)
    if not SHARED.exists():
        print(f"skipped: {SHARED} is not available (the scans live in ../shared/data or $DDE_SHARED_DATA)",
              file=sys.stderr)
        return 2
    avail = peers_available()
    skipped, peer_names = {}, []
    for p in a.peers:
        why = avail.get(p, f"unknown peer {p!r}")
        if why is None:
            peer_names.append(p)
        else:
            skipped[p] = why
            print(f"peer {p} skipped: {why}", file=sys.stderr)
    t0 = time.perf_counter()
    cfg0 = _config(())
    code = _code_state()
    cases = []
    i = 0
    for name in a.meshes:  # the ground-truth cases
        V, F, tex, p = load_clean(name, cfg0)
        for s in a.sigmas:
            seed = a.seed + i
            i += 1
            cases.append(Case(f"{name} σ={s:g}h", p.name, add_noise(V, F, s, seed), F, tex, clean=V,
                              sigma=s, seed=seed))
    for name in a.real:
        V, F, tex, p = load_clean(name, cfg0)
        cases.append(Case(f"{name} (real noise)", p.name, V, F, tex))
    rows, png_src = [], None
    for case in cases:  # one case at a time
        case.targets = {f: f * case.input_metrics["measure"] for f in a.target_fractions}
        case.target = case.targets[a.target_fractions[0]]
        print(f"{case.label}: {case.V0.shape[0]} V, h={case.h:.4g}, input {case.describe()['measure']} "
              f"{case.input_metrics['measure']:.4f} h, target {case.target:.4f} h", flush=True)
        row, outputs = bench_case(case, a, peer_names)
        for m, r in row["methods"].items():
            mt = r["matched"]
            x = mt.get("metrics") or {}
            print(f"  {m:16s} " + (f"matched {x.get('measure', 0):.4f}: tex {_num(x.get('tex_stretch_mean'), 4)} "
                                   f"local {_num(x.get('local_stretch_mean'), 4)} conf {_num(x.get('conformal_mean'), 4)} "
                                   f"sharpH {_num(x.get('sharp_hausdorff'))}"
                                   if mt.get("reached") else f"NOT REACHED: {mt.get('reason')}"), flush=True)
        rows.append(row)
        if not a.no_png and case.texture is not None and case.ground_truth and (
                png_src is None or (case.sigma or 0) > (png_src[0].sigma or 0)):
            png_src = (case, outputs, row)  # the noisiest textured case
        elif not a.no_png and png_src is None and case.ground_truth and case is cases[-1]:
            png_src = (case, outputs, row)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    png, png_case = None, None
    if png_src is not None:
        try:
            render_png(out / "smoothing.png", *png_src)
            png = "smoothing.png"
            png_case = png_src[0].label
        except Exception as exc:
            print(f"picture failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            traceback.print_exc()
    tg = targets(rows, a.target_fractions)
    meta = {"command": ("python scripts/bench_smoothing.py " + " ".join(sys.argv[1:] if argv is None else argv)).strip(),
            "platform": platform.platform(), "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M"),
            "target_fraction": a.target_fractions[0], "target_fractions": a.target_fractions, "sigmas": a.sigmas, "seed": a.seed,
            "attachments": a.attachments, "attachments_real": a.attachments_real, "iterations": a.iterations,
            "sharp_fraction": SHARP_FRACTION, "peers": peer_names, "skipped_peers": skipped,
            "dde_overrides": a.dde_overrides, "dde_stages": list(DDE_STAGES), "code": code,
            "versions": _versions(), "png": png, "png_case": png_case, "seconds_total": time.perf_counter() - t0}
    md_text = markdown(rows, tg, meta)
    (out / "smoothing.md").write_text(md_text)
    (out / "smoothing.json").write_text(json.dumps({"meta": meta, "targets": tg, "rows": rows}, indent=1,
                                                   default=json_default))
    print()
    print(md_text)
    print("targets:")
    for t in tg:
        print(f"  {'met   ' if t['met'] else 'MISSED'}  {t['target']}: {t['measured']}")
    print(f"wrote {out / 'smoothing.md'}, {out / 'smoothing.json'}" + (f", {out / png}" if png else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
