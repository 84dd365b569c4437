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
