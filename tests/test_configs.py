"""Every config group composes, and every option of the pipeline can be overridden."""
import pytest

from conftest import ROOT, compose


@pytest.mark.parametrize("group", sorted(p.name for p in (ROOT / "configs").iterdir() if p.is_dir()))
def test_every_option_of_every_group_composes(group):
    for opt in sorted((ROOT / "configs" / group).glob("*.yaml")):
        cfg = compose(["input=x.ply", f"{group}={opt.stem}"])
        assert group in cfg


def test_defaults_and_overrides():
    cfg = compose(["input=a.ply", "fill.min_angle_deg=25", "charts=per_hole", "optimize.max_iterations=3"])
    assert cfg.fill.min_angle_deg == 25 and cfg.charts.strategy == "per_hole"
    assert cfg.optimize.max_iterations == 3
    assert list(cfg.chain) == ["load", "cleanup", "blend", "holes", "charts", "dde", "merge", "extrapolate", "smooth", "metrics", "save"]


def test_the_fill_options_carry_the_initial_guess_and_refuse_an_unknown_one():
    from dde.errors import ConfigError
    from stages.dde import fill_options

    assert fill_options(compose(["input=a.ply"])).initial_guess == "biharmonic"
    assert fill_options(compose(["input=a.ply", "fill.initial_guess=harmonic"])).initial_guess == "harmonic"
    with pytest.raises(ConfigError, match="fill.initial_guess must be one of"):
        fill_options(compose(["input=a.ply", "fill.initial_guess=cubic"]))


def test_the_fill_options_carry_outline_area_and_refuse_an_unknown_one():
    from dde.errors import ConfigError
    from stages.dde import fill_options

    assert fill_options(compose(["input=a.ply"])).outline_area == "empty"
    assert fill_options(compose(["input=a.ply", "fill.outline_area=all"])).outline_area == "all"
    with pytest.raises(ConfigError, match="fill.outline_area must be one of"):
        fill_options(compose(["input=a.ply", "fill.outline_area=some"]))


def test_the_fill_options_carry_inner_fairness():
    from stages.dde import fill_options

    o = fill_options(compose(["input=a.ply"]))
    # the default: the harmonic limit of the smoothing (dde.fairness.smooth_parameterization)
    assert o.inner_fairness is True and o.inner_fairness_iterations is None
    o = fill_options(compose(["input=a.ply", "fill.inner_fairness_iterations=50"]))
    assert o.inner_fairness_iterations == 50


def _leaves(d, prefix=""):
    """``(key, value)`` of every leaf of a config container, Hydra's own keys left out."""
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if key == "hydra":
            continue
        if isinstance(v, dict):
            yield from _leaves(v, key)
        else:
            yield key, v


@pytest.mark.parametrize("group", sorted(p.name for p in (ROOT / "configs").iterdir() if p.is_dir()))
def test_the_shipped_configs_are_valid_and_every_number_and_switch_has_a_domain(group):
    """Every option of every group passes the value checks (stages/validate.py), and every
    number or true/false value it sets has a rule there, so that a new key cannot skip
    them."""
    from omegaconf import OmegaConf
    from stages.validate import RULES, config_problems

    for opt in sorted((ROOT / "configs" / group).glob("*.yaml")):
        cfg = compose(["input=x.ply", f"{group}={opt.stem}"] + (["dataset.path=/tmp"] if opt.stem == "folder" else []))
        assert config_problems(cfg) == [], opt
        for key, v in _leaves(OmegaConf.to_container(cfg, resolve=False)):
            if isinstance(v, (bool, int, float)) and not key.startswith("dataset."):
                assert key in RULES, f"{key} ({opt.name}) has no domain in stages/validate.py:RULES"


BAD = [("fill.area_scale=-1", "fill.area_scale must be a number in (0, inf)"),
       ("fill.area_scale=0", "fill.area_scale must be a number in (0, inf)"),
       ("fill.area_scale=abc", "got 'abc'"),
       ("fill.min_angle_deg=45", "fill.min_angle_deg must be a number in [0, 34]"),
       ("fill.min_new_angle_deg=200", "fill.min_new_angle_deg must be a number in [0, 60]"),
       ("fill.max_dihedral_loop=-5", "fill.max_dihedral_loop must be an integer in [0, inf)"),
       ("fill.skinny_max_rounds=1.5", "fill.skinny_max_rounds must be an integer"),
       ("fill.reject_crossings=maybe", "fill.reject_crossings must be true or false, got 'maybe'"),
       ("cleanup.merge_distance_rel_diag=nan", "cleanup.merge_distance_rel_diag must be a number in [0, inf)"),
       ("holes.tube_end_max_alignment=2", "holes.tube_end_max_alignment must be a number in [0, 1]"),
       ("extrapolate.distance_rel_diag=-0.1", "extrapolate.distance_rel_diag must be a number in (0, inf) or null"),
       ("optimize.max_iterations=-1", "optimize.max_iterations must be an integer in [0, inf)"),
       ("fill.time_budget_s=-1", "fill.time_budget_s must be a number in [0, inf) or null (seconds)"),
       ("charts.min_ring_width_edges=9", "charts.min_ring_width_edges (9) must not exceed charts.max_ring_width_edges (6)")]


@pytest.mark.parametrize("override,message", BAD)
def test_a_value_outside_its_domain_is_a_config_error_naming_the_key(tmp_path, override, message):
    """Before, these ran without a word (a negative area scale, an angle guard of 200°),
    ended in an internal error from inside the fill ('abc'), or never ended (Triangle at
    45°).  The run now stops before the first stage with one typed error, naming the key,
    its domain and unit, and the input file; the report says so."""
    import json
    from conftest import DATA
    from dde.errors import ConfigError
    from stages.pipeline import repair_arrays, run_pipeline

    cfg = compose([f"input={DATA / 'bunny_5k_holes.ply'}", override])
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")) as e:
        run_pipeline(cfg, tmp_path)
    assert e.value.path == str(DATA / "bunny_5k_holes.ply")
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["status"] == "failed" and rep["error"]["type"] == "ConfigError" and rep["stages"] == []
    with pytest.raises(ConfigError):
        repair_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], cfg)


def test_every_value_outside_its_domain_is_listed_at_once():
    from stages.validate import config_problems

    probs = config_problems(compose(["input=x.ply", "fill.area_scale=-1", "optimize.rel_gradient=-1",
                                     "save.ascii=2"]))
    assert [p.split()[0] for p in probs] == ["fill.area_scale", "optimize.rel_gradient", "save.ascii"]
