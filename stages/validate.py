"""Typed checks of the config's numeric and true/false values, before any stage runs.

Hydra checks the keys and the config groups (``optimize=foo`` and ``fill.typo=1`` are
refused), and each stage checks its own choices (``fill.last_resort`` ...).  Numbers were
taken as given: ``fill.area_scale=-1`` and ``fill.min_new_angle_deg=200`` ran without a
word, ``fill.area_scale=abc`` ended in an internal error from deep inside the fill, and
``fill.min_angle_deg=45`` never ended (Triangle's quality refinement is not guaranteed to
terminate above about 34°: the demo scan ran over 120 s at 45°, 3.6 s at 34°).  Here
every such value has its domain and unit, and :func:`check_config` raises one
:class:`~dde.errors.ConfigError` that lists every value outside its domain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from omegaconf import OmegaConf

from dde.errors import ConfigError
from dde.triangulate import MAX_MIN_ANGLE_DEG


@dataclass(frozen=True)
class Num:
    """A number ``lo <(=) v <(=) hi`` (``None``: unbounded), an integer with ``integer``,
    ``null`` allowed with ``null``; ``what``: its unit or meaning, for the message."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    null: bool = False
    what: str = ""

    def problem(self, v) -> str | None:
        if v is None:
            return None if self.null else "must be set"
        kind = "an integer" if self.integer else "a number"
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return f"must be {kind}"
        if not math.isfinite(v):
            return "must be finite"
        if self.integer and not float(v).is_integer():
            return "must be an integer"
        low = self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo)
        high = self.hi is not None and (v >= self.hi if self.hi_open else v > self.hi)
        if low or high:
            return "must be in " + self.domain()
        return None

    def domain(self) -> str:
        a = "(-inf" if self.lo is None else ("(" if self.lo_open else "[") + f"{self.lo:g}"
        b = "inf)" if self.hi is None else f"{self.hi:g}" + (")" if self.hi_open else "]")
        return f"{a}, {b}"

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a number"
        return f"{kind} in {self.domain()}" + (" or null" if self.null else "") + (f" ({self.what})" if self.what else "")


BOOL = "bool"


def _count(lo: int = 0, what: str = "a count", null: bool = False) -> Num:
    return Num(lo=lo, integer=True, null=null, what=what)


def _pos(what: str, null: bool = False) -> Num:
    return Num(lo=0, lo_open=True, null=null, what=what)


def _nonneg(what: str, null: bool = False) -> Num:
    return Num(lo=0, null=null, what=what)


# Triangle's -q bound: guaranteed to end up to 20.7°, in practice up to about 34°
TRIANGLE_ANGLE = Num(lo=0, hi=MAX_MIN_ANGLE_DEG,
                     what=f"degrees; Triangle's refinement may not end above {MAX_MIN_ANGLE_DEG:g}")
GUARD_ANGLE = Num(lo=0, hi=60, what="degrees; no triangle has a smallest angle above 60")
BUDGET = Num(lo=0, null=True, what="seconds")
FRACTION = Num(lo=0, hi=1, what="a fraction")

RULES: dict = {
    "cleanup.merge_distance_rel_diag": _nonneg("relative to the bounding-box diagonal"),
    "cleanup.remove_duplicated_vertices": BOOL,
    "cleanup.remove_degenerate_triangles": BOOL,
    "cleanup.remove_duplicated_triangles": BOOL,
    "cleanup.remove_non_manifold_edges": BOOL,
    "cleanup.orient": BOOL,
    "cleanup.max_orient_rounds": _count(),
    "cleanup.min_component_faces": _count(what="a count of faces"),
    "cleanup.min_component_area_rel": FRACTION,
    "blend.max_gap_rel_diag": _pos("relative to the bounding-box diagonal", null=True),
    "blend.max_gap_mean_edges": _pos("mean edge lengths", null=True),
    "blend.min_fragment_faces": _count(what="a count of faces"),
    "blend.export_placement": BOOL,
    "blend.closing_scale": _pos("a multiple of max_gap"),
    "blend.gap_weight_scale": _pos("a multiple of max_gap"),
    "blend.area_scale": _pos("a multiple of the mean triangle area along the gap"),
    "blend.local_rings": _count(1, "a count of face rings"),
    "blend.min_angle_deg": TRIANGLE_ANGLE,
    "blend.max_new_vertices": _count(what="a count of vertices"),
    "blend.spacing_scale": _pos("a multiple of the median border edge"),
    "blend.margin_rel_spacing": _nonneg("a multiple of the spacing"),
    "blend.min_new_angle_deg": GUARD_ANGLE,
    "blend.time_budget_s": BUDGET,
    "holes.fill_all": BOOL,
    "holes.max_hole_edges": _count(what="a count of edges"),
    "holes.max_hole_perimeter_rel_diag": _nonneg("relative to the bounding-box diagonal"),
    "holes.border_isoperimetric_min": _nonneg("L^2 / (4 pi A)"),
    "holes.tube_end_max_alignment": FRACTION,
    "holes.tube_end_max_coherence": FRACTION,
    "charts.ring_width_edges": _count(1, "a count of edges"),
    "charts.min_ring_width_edges": _count(1, "a count of edges"),
    "charts.max_ring_width_edges": _count(1, "a count of edges"),
    "charts.retry_per_hole": BOOL,
    "charts.global_max_faces": _count(what="a count of faces"),
    "charts.report_atlas": BOOL,
    "charts.atlas_chart_faces": _count(1, "a count of faces"),
    "charts.max_conformal_distortion": Num(lo=1, what="sigma_max / sigma_min"),
    "fill.local_rings": _count(1, "a count of face rings"),
    "fill.area_scale": _pos("a multiple of the reference mean triangle area"),
    "fill.min_angle_deg": TRIANGLE_ANGLE,
    "fill.max_new_vertices": _count(what="a count of vertices"),
    "fill.projection_fallback": BOOL,
    "fill.min_new_angle_deg": GUARD_ANGLE,
    "fill.max_fold_deg": Num(lo=0, hi=180, lo_open=True, null=True, what="degrees"),
    "fill.accept_forced_folds": BOOL,
    "fill.reject_crossings": BOOL,
    "fill.max_dihedral_loop": _count(what="a count of outline edges"),
    "fill.last_resort_min_angle_deg": GUARD_ANGLE,
    "fill.skinny_max_rounds": _count(),
    "fill.skinny_round_iterations": _count(),
    "fill.inner_fairness": BOOL,
    "fill.inner_fairness_iterations": _count(null=True),
    "fill.time_budget_s": BUDGET,
    "optimize.rel_decrease": _nonneg("dimensionless"),
    "optimize.rel_gradient": _nonneg("dimensionless"),
    "optimize.max_iterations": _count(),
    "optimize.warm_start_sqp_iterations": _count(),
    "optimize.reuse_factorization": BOOL,
    "extrapolate.distance_rel_diag": _pos("relative to the bounding-box diagonal", null=True),
    "extrapolate.distance_mean_edges": _pos("mean edge lengths", null=True),
    "extrapolate.export_charts": BOOL,
    "extrapolate.chart_rings": _count(1, "a count of face rings"),
    "extrapolate.min_chart_rings": _count(1, "a count of face rings"),
    "extrapolate.max_chart_rings": _count(1, "a count of face rings"),
    "extrapolate.area_scale": _pos("a multiple of the mean triangle area along the border"),
    "extrapolate.local_rings": _count(1, "a count of face rings"),
    "extrapolate.min_angle_deg": TRIANGLE_ANGLE,
    "extrapolate.max_new_vertices": _count(what="a count of vertices"),
    "extrapolate.spacing_scale": _pos("a multiple of the median border edge"),
    "extrapolate.smooth_iterations": _count(),
    "extrapolate.margin_rel_spacing": _nonneg("a multiple of the spacing"),
    "extrapolate.extrapolation_neighbours": _count(1, "a count of border vertices"),
    "extrapolate.calibration_iterations": _count(),
    "extrapolate.skinny_max_rounds": _count(),
    "extrapolate.skinny_round_iterations": _count(),
    "extrapolate.warm_start_sqp_iterations": _count(),
    "extrapolate.bite_max_rings": _count(what="a count of face rings"),
    "extrapolate.bite_max_fraction": FRACTION,
    "extrapolate.min_new_angle_deg": GUARD_ANGLE,
    "extrapolate.reject_crossings": BOOL,
    "extrapolate.time_budget_s": BUDGET,
    "smooth.radius_rel_diag": _pos("relative to the bounding-box diagonal"),
    "smooth.rings": _count(what="a count of edges"),
    "smooth.k_sigma": _pos("a multiple of the noise level"),
    "smooth.noise_rings": _count(1, "a count of rings"),
    "smooth.noise_dilate": _count(what="a count of rings"),
    "smooth.falloff_rings": _count(what="a count of rings"),
    "smooth.attachment": _nonneg("dimensionless"),
    "smooth.normal_rings": _count(what="a count of rings"),
    "smooth.warm_start_sqp_iterations": _count(),
    "smooth.guard_min_angle_deg": GUARD_ANGLE,
    "smooth.guard_rounds": _count(),
    "smooth.guard_crossings": BOOL,
    "smooth.reparameterize": _count(),
    "smooth.support_rings": _count(what="a count of rings"),
    "smooth.max_patch_faces": _count(1, "a count of faces"),
    "smooth.atlas_chart_faces": _count(1, "a count of faces"),
    "smooth.sweeps": _count(1),
    "smooth.time_budget_s": BUDGET,
    "metrics.enabled": BOOL,
    "metrics.self_intersections": BOOL,
    "metrics.distance_to_input": BOOL,
    "save.ascii": BOOL,
    "save.write_colors": BOOL,
    "save.write_normals": BOOL,
    "save.write_texture": BOOL,
    "debug": BOOL,
    "resume": BOOL,
    "report_html": BOOL,
}

# (smaller, larger): the first may not exceed the second
ORDERS = [("charts.min_ring_width_edges", "charts.max_ring_width_edges"),
          ("extrapolate.min_chart_rings", "extrapolate.max_chart_rings")]

_ABSENT = object()


def _value(cfg, key: str):
    try:
        return OmegaConf.select(cfg, key, default=_ABSENT)
    except Exception:  # an interpolation that does not resolve: its own error, where it is used
        return _ABSENT


def config_problems(cfg) -> list[str]:
    """Every value of :data:`RULES` outside its domain, and every pair of :data:`ORDERS`
    out of order, as ``"key must be ..., got value"``; keys the config does not have are
    skipped (a config without that group)."""
    out = []
    for key, rule in RULES.items():
        v = _value(cfg, key)
        if v is _ABSENT:
            continue
        if rule == BOOL:
            if not isinstance(v, bool):
                out.append(f"{key} must be true or false, got {v!r}")
            continue
        if rule.problem(v):
            out.append(f"{key} must be {rule.describe()}, got {v!r}")
    for a, b in ORDERS:
        va, vb = _value(cfg, a), _value(cfg, b)
        if isinstance(va, (int, float)) and isinstance(vb, (int, float)) and va > vb:
            out.append(f"{a} ({va!r}) must not exceed {b} ({vb!r})")
    return out


def check_config(cfg) -> None:
    """Raise :class:`~dde.errors.ConfigError` listing :func:`config_problems`, if any."""
    problems = config_problems(cfg)
    if problems:
        raise ConfigError("invalid config: " + "; ".join(problems))
