"""Interactive border editing (Lévy 2003, §1.2, step 7 and Figure 1-D/E): the engine side.

An :class:`EditSession` holds one border of one scan.  At start it runs the pipeline's
in-memory stages up to *extrapolate* (load, cleanup, holes, charts, dde, merge: the
stage functions of :data:`stages.pipeline.STAGES`), then cuts the border's ring chart
and parameterizes it once (:func:`stages.extrapolate.prepare_border`).  Every edit is a
closed polygon in that chart's parameter space; :meth:`EditSession.edit` moves the
border there with :func:`stages.extrapolate.run` in polygon mode on a copy of the
state before extrapolation, given the polygon and the prepared chart: the band
triangulation, the MES optimization and paper step 6 of that chart only (steps 3 to 6),
the same code as ``dde-pipeline extrapolate=polygon``.  Moving the border outward
extrapolates the surface; moving it inward crops it.

A refused edit (a border that crosses itself, one that would cut the scan apart or
crop the whole chart, any :class:`~dde.errors.DDEError` of the engine) raises
:class:`EditRefused` with the engine's message and leaves the session in its last good
state.  Undo and redo walk the history of good states.  :meth:`EditSession.save`
writes the polygon (the ``extrapolate=polygon`` file format, with the border id and the
chart width) and replays it with :func:`stages.pipeline.run_pipeline` into the run
directory: the mesh, ``report.json`` and the rest of a run, as the batch writes them.

The web app (:mod:`stages.edit_server`, ``dde-edit``) is a thin HTTP layer over this
class.  What this does not do: edit several borders at once (one session, one border;
``extrapolate.borders=[id]`` picks it), or move old vertices (the engine never does).
"""
from __future__ import annotations

import copy
import re
import shlex
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from dde.errors import ConfigError, DDEError
from dde.extrapolate import border_scale, resample_closed, variable_offset
from dde.topology import face_components
from dde.triangulate import polygon_self_intersections, polygon_signed_area
from . import extrapolate
from .io import write_json
from .state import MeshState

HISTORY_LIMIT = 200  # good states kept for undo (a count)


class EditRefused(DDEError):
    """An edit the engine cannot carry out; the session keeps its last good state."""


@dataclass
class Snapshot:
    """One good state of the session: the polygon (``None``: the unedited scan) and the
    mesh it gives."""

    polygon: np.ndarray | None     # (p, 2) the border in the chart's parameter space
    state: MeshState               # the mesh after extrapolation
    seconds: float = 0.0           # how long the edit took, wall clock
    info: dict = field(default_factory=dict)


def _copy_state(state: MeshState) -> MeshState:
    """A copy that :func:`stages.extrapolate.run` may change (it updates the state in
    place: loops' reasons, the report, the arrays)."""
    return copy.deepcopy(state)


class EditSession:
    """One border of one scan, edited in its chart's parameter space.

    Parameters
    ----------
    cfg : a composed pipeline config (:func:`stages.api.compose_config`) with ``input``
        set; ``extrapolate.mode`` is taken as ``polygon`` whatever it says.  The border is
        ``extrapolate.borders`` (one id) or, for ``all`` / ``longest``, the longest border.
        ``extrapolate.polygon_file``, when set, is the starting polygon (a saved edit to
        go on with).
    overrides : the command line's overrides, repeated in the replay command.
    """

    def __init__(self, cfg, overrides=()):
        from .pipeline import STAGES

        cfg = copy.deepcopy(cfg)
        OmegaConf.set_struct(cfg, False)
        cfg.extrapolate.mode = "polygon"
        start_file = OmegaConf.select(cfg, "extrapolate.polygon_file", throw_on_missing=False)
        if OmegaConf.is_missing(cfg.extrapolate, "polygon_file"):
            start_file = None
        cfg.extrapolate.polygon_file = None
        self.cfg = cfg
        self.input = str(cfg.input)
        self.user_overrides = [o for o in overrides if not o.split("=", 1)[0].lstrip("+~").startswith(
            ("input", "extrapolate.polygon_file", "extrapolate.borders", "extrapolate.mode", "output_dir"))
            and o != "extrapolate=polygon"]
        self.lock = threading.RLock()  # one edit at a time; views read a consistent state
        t0 = time.perf_counter()
        state = None
        ctx = {"input": self.input, "out_dir": None}
        for name in cfg.chain:  # the stages before extrapolate, as the pipeline runs them
            if name == "extrapolate":
                break
            state = STAGES[name](state, cfg, ctx)
        if state is None:
            raise ConfigError("the stage chain has no stage before extrapolate (it must load the mesh)")
        start = extrapolate.load_polygon(start_file) if start_file else None
        spec = cfg.extrapolate.borders
        if start is not None and start[1] is not None:
            spec = [start[1]]
        ids = extrapolate.select_borders(state, spec)
        if not ids:
            top = sorted(state.loops, key=lambda L: -L.perimeter)[:5]
            listing = ", ".join(f"{L.id} ({L.edges} edges)" for L in top) or "none"
            raise ConfigError("the scan has no open border to edit (the holes stage fills every boundary "
                              f"loop): name one with extrapolate.borders=[<loop id>]; the longest loops: "
                              f"{listing}", self.input)
        if len(ids) > 1:
            if not isinstance(spec, str):
                raise ConfigError(f"the editor moves one border, extrapolate.borders lists {ids}")
            ids = [max(ids, key=lambda i: state.loops[i].perimeter)]
        self.border = int(ids[0])
        _, state.face_component = face_components(state.F, state.V.shape[0])
        self.base = state
        self.opts = extrapolate.extend_options(cfg)
        widths = [int(start[2])] if start is not None and start[2] is not None \
            else extrapolate.chart_widths(cfg.extrapolate)
        reasons = []
        self.prepared = None
        for w in widths:  # a handful of widths, as the pipeline tries them
            got, why = extrapolate.prepare_border(state, self.border, w, self.opts)
            if got is not None:
                self.prepared = got
                break
            reasons.append(f"{w} rings: {why}")
        if self.prepared is None:
            raise ConfigError(f"border {self.border}: no usable chart ({'; '.join(reasons)})", self.input)
        self.rings = int(self.prepared["chart"].ring_width)
        loop = self.prepared["loop"]
        UV = self.prepared["UV"]
        self.original = UV[loop].copy()
        # model units per uv unit along the border (LSCM is conformal: one scale)
        self.scale = float(np.median(border_scale(self.prepared["V"], UV, self.prepared["chart"].F, loop)))
        self.startup_seconds = time.perf_counter() - t0
        self.history: list[Snapshot] = [Snapshot(None, state)]
        self.pos = 0
        self.edits = 0
        if start is not None:
            self.edit(start[0])

    # ------------------------------------------------------------------ state
    @property
    def current(self) -> Snapshot:
        return self.history[self.pos]

    @property
    def polygon(self) -> np.ndarray:
        """The current border in parameter space (the original border before any edit)."""
        p = self.current.polygon
        return self.original if p is None else p

    # ------------------------------------------------------------------ edits
    def check_polygon(self, polygon) -> np.ndarray:
        """The polygon as a ``(p, 2)`` array, or :class:`EditRefused` saying what is wrong
        (the engine's own checks follow in :meth:`edit`)."""
        try:
            P = np.asarray(polygon, dtype=np.float64)
        except (TypeError, ValueError):
            raise EditRefused("the border must be a list of [u, v] points") from None
        if P.ndim != 2 or P.shape[1] != 2 or P.shape[0] < 3:
            raise EditRefused(f"the border needs 3 or more [u, v] points, got shape {P.shape}")
        if not np.all(np.isfinite(P)):
            raise EditRefused("the border has a non-finite coordinate")
        nx = polygon_self_intersections(P)
        if nx:
            raise EditRefused(f"the border crosses itself ({nx} crossing{'s' if nx > 1 else ''}): "
                              "move the point back or delete it")
        if abs(polygon_signed_area(P)) <= 0:
            raise EditRefused("the border encloses no area")
        return P

    def edit(self, polygon) -> Snapshot:
        """Move the border to ``polygon`` (``(p, 2)``, the chart's uv): steps 3 to 6 on the
        chart, through :func:`stages.extrapolate.run`.  Returns the new state; raises
        :class:`EditRefused` (the session unchanged) when the engine refuses it."""
        P = self.check_polygon(polygon)
        with self.lock:
            t0 = time.perf_counter()
            st = _copy_state(self.base)
            try:
                st = extrapolate.run(st, self.cfg, given_polygon=(P, self.border, self.rings),
                                     prepared={self.border: self.prepared})
            except DDEError as exc:
                raise EditRefused(self._refusal(exc)) from None
            snap = Snapshot(P, st, time.perf_counter() - t0, self._info(st))
            del self.history[self.pos + 1:]
            self.history.append(snap)
            if len(self.history) > HISTORY_LIMIT:
                del self.history[1:len(self.history) - HISTORY_LIMIT + 1]
            self.pos = len(self.history) - 1
            self.edits += 1
            return snap

    def _refusal(self, exc: DDEError) -> str:
        """The engine's reason, without the batch's wrapping, with what to do about it."""
        msg = exc.message
        prefix = f"border {self.border} could not be moved to the polygon: "
        msg = msg[len(prefix):] if msg.startswith(prefix) else msg
        msg = re.sub(r"^[A-Za-z]+Error: ", "", msg)
        if "other boundary" in msg or "crops the whole chart" in msg:
            msg = (f"the border reaches past the edited chart ({self.rings} face rings around the border); "
                   "to crop deeper, restart dde-edit with extrapolate.chart_rings=<more> "
                   "extrapolate.max_chart_rings=<more>")
        return f"refused: {msg}"

    def offset(self, distance_mean_edges: float) -> Snapshot:
        """Move the whole current border by ``distance_mean_edges`` (in mean edge lengths
        of the mesh; negative: inward, a crop), converted to parameter space with the
        border's median 3D/uv scale, as a variable offset
        (:func:`dde.extrapolate.variable_offset`) resampled to the current point count."""
        d = float(distance_mean_edges)
        if not np.isfinite(d) or d == 0.0:
            raise EditRefused(f"the offset must be a non-zero number of mean edge lengths, got {distance_mean_edges!r}")
        P = np.asarray(self.polygon, dtype=np.float64)
        if polygon_signed_area(P) < 0:
            P = P[::-1]
        r = abs(d) * self.base.mean_edge_length / self.scale  # uv units
        side_out = self.prepared_side() == "outer"
        grow = (d > 0) == side_out  # the polygon grows when the surface is its inside and d > 0
        try:
            Q = variable_offset(P, np.full(P.shape[0], r), "outer" if grow else "inner")
        except DDEError as exc:
            raise EditRefused(self._refusal(exc)) from None
        per = float(np.sum(np.linalg.norm(Q - np.roll(Q, -1, axis=0), axis=1)))
        Q = resample_closed(Q, per / max(P.shape[0], 8))
        return self.edit(Q)

    def prepared_side(self) -> str:
        """``"outer"`` when the surface is inside the border in parameter space (a scan's
        edge), ``"inner"`` for the rim of a hole."""
        return "outer" if polygon_signed_area(self.original) > 0 else "inner"

    def undo(self) -> Snapshot:
        with self.lock:
            if self.pos == 0:
                raise EditRefused("nothing to undo")
            self.pos -= 1
            return self.current

    def redo(self) -> Snapshot:
        with self.lock:
            if self.pos >= len(self.history) - 1:
                raise EditRefused("nothing to redo")
            self.pos += 1
            return self.current

    # ------------------------------------------------------------------ output
    def replay_overrides(self, polygon_path: Path, out_dir: Path) -> list[str]:
        """The ``dde-pipeline`` overrides that replay the current edit in batch."""
        over = [f"input={self.input}", "extrapolate=polygon", f"extrapolate.polygon_file={polygon_path}",
                f"extrapolate.borders=[{self.border}]", f"output_dir={out_dir}"]
        return over + self.user_overrides

    def save(self, out_dir: str | Path) -> dict:
        """Write ``border_<id>_polygon.json`` (the ``extrapolate=polygon`` format) and
        replay it with :func:`stages.pipeline.run_pipeline` into ``out_dir`` (the mesh,
        ``report.json``, manifest, metrics, report.html), plus ``edit.json`` (the replay
        command and the edit's timings).  Returns the paths and whether the saved mesh is
        the session's."""
        from .io import read_mesh
        from .pipeline import run_pipeline

        with self.lock:
            snap = self.current
        if snap.polygon is None:
            raise EditRefused("nothing to save: the border has not been edited yet")
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        poly = out / f"border_{self.border}_polygon.json"
        write_json(poly, {"border": self.border, "chart_rings": self.rings,
                          "polygon_uv": snap.polygon.tolist(),
                          "note": "extrapolate=polygon file written by dde-edit; replay with the command "
                                  "in edit.json"})
        cfg = copy.deepcopy(self.cfg)
        OmegaConf.set_struct(cfg, False)
        cfg.extrapolate.polygon_file = str(poly)
        cfg.extrapolate.borders = [self.border]
        cfg.output_dir = str(out)
        report = run_pipeline(cfg, out)
        mesh = Path(report["output"]["path"])
        V, F, _, _ = read_mesh(mesh)
        # the same stage functions on the same arrays: the same mesh, to the bit (unless a
        # stage after extrapolate, such as smooth=region, changes it)
        same = bool(np.array_equal(F, snap.state.F) and np.array_equal(V, snap.state.V))
        cmd = "dde-pipeline " + " ".join(shlex.quote(a) for a in self.replay_overrides(poly, out))
        edit_json = write_json(out / "edit.json", {
            "input": self.input, "border": self.border, "chart_rings": self.rings, "polygon": str(poly),
            "replay": cmd, "saved_mesh_matches_session": same, "edits": self.edits,
            "edit_seconds": snap.seconds, "startup_seconds": self.startup_seconds})
        return {"mesh": str(mesh), "polygon": str(poly), "report": str(out / "report.json"),
                "edit": str(edit_json), "replay": cmd, "matches_session": same}

    # ------------------------------------------------------------------ views
    def _info(self, st: MeshState) -> dict:
        rep = st.report.get("extrapolation", {})
        rec = next((b for b in rep.get("borders", []) if b.get("id") == self.border), {})
        return {k: rec.get(k) for k in ("new_vertices", "new_faces", "removed_faces", "border_moved",
                                         "flipped_uv_triangles") if k in rec}

    def chart_view(self) -> dict:
        """What the parameter-space view draws once: the chart's uv and faces, the
        original border."""
        c = self.prepared["chart"]
        return {"uv": self.prepared["UV"].tolist(), "faces": c.F.tolist(), "original": self.original.tolist(),
                "border": self.border, "chart_rings": self.rings, "side": self.prepared_side(),
                "mean_edge_length": self.base.mean_edge_length, "uv_scale": self.scale,
                "input": self.input}

    def view(self) -> dict:
        """The current state for both views: the polygon, the band's triangulation in uv
        (the chart's uv then the new points; the cropped chart faces), the 3D mesh."""
        import base64

        with self.lock:
            snap, pos, last = self.current, self.pos, len(self.history) - 1
        st = snap.state
        poly = self.original if snap.polygon is None else snap.polygon
        out = {"polygon": poly.tolist(), "edited": snap.polygon is not None, "pos": pos,
               "can_undo": pos > 0, "can_redo": pos < last,
               "edits": self.edits, "seconds": snap.seconds, "info": snap.info,
               "band": None, "removed": []}
        ext = next((x for b, _, x in st.extensions if b == self.border), None)
        if ext is not None:
            out["band"] = {"uv": ext.uv.tolist(), "faces": ext.faces.tolist()}
            out["removed"] = np.nonzero(ext.removed_faces)[0].tolist()
        kind = np.zeros(st.F.shape[0], dtype=np.uint8)
        groups = list(st.new_face_groups or [])
        for g in groups:
            kind[g] = 1
        if ext is not None and groups:
            kind[groups[-1]] = 2
        b64 = lambda a: base64.b64encode(np.ascontiguousarray(a).tobytes()).decode("ascii")
        out["mesh"] = {"vertices": b64(st.V.astype("<f4")), "faces": b64(st.F.astype("<u4")),
                       "kind": b64(kind), "n": int(st.V.shape[0]), "m": int(st.F.shape[0])}
        return out
