"""Tests of the scenario families (adoc_cvx.scenarios): generated scenarios are valid by
construction and reproducible, the true-map solvability label is right both ways, the
built-in family scenarios are what their recipes generate, and ``adoc-cvx scenarios``."""

from __future__ import annotations

import math
from importlib import resources

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from adoc_cvx import cli
from adoc_cvx.config import builtin_scenarios, config_to_dict, dump_config, load_config
from adoc_cvx.exceptions import ConfigError
from adoc_cvx.scenarios import (
    BUILTIN_RECIPES,
    BUILTIN_VARIANTS,
    FAMILIES,
    builtin_recipe_yaml,
    builtin_variant_yaml,
    collocation_variance,
    crowd_rho_robot,
    family_names,
    family_parameters,
    generate,
    is_solvable,
    scenario_document,
    solvability,
)

#: Small versions of every family (regions of at most 16 x 12 km, few robots).
SMALL: dict[str, dict] = {
    "walls": {"width": 12.0, "height": 10.0, "robots": 20, "gap_width": 1.5},
    "clutter": {"width": 12.0, "height": 10.0, "robots": 20, "n_discs": 5, "n_polygons": 3},
    "maze": {"width": 14.0, "height": 10.0, "robots": 20, "n_walls": 3, "gap_width": 1.5},
    "narrow": {"width": 10.0, "height": 8.0, "robots": 20},
    "goals": {
        "width": 16.0,
        "height": 12.0,
        "robots": 20,
        "n_goals": 4,
        "goal_spacing": 3.0,
        "n_discs": 3,
    },
    "crowd": {"width": 12.0, "height": 10.0, "robots": 800},
    "crossing": {"width": 8.0, "height": 10.0, "robots": 20, "lane_separation": 6.5},
}


def _check_valid(cfg) -> None:
    """What 'valid by construction' promises, checked independently of load_config."""
    assert load_config(config_to_dict(cfg)) == cfg  # the one validation path accepts it
    upper = np.array([cfg.region.width, cfg.region.height])
    shapes = (*cfg.obstacles.truth, *cfg.obstacles.prior)
    for gmm in (cfg.initial, cfg.goal):
        assert np.all((gmm.means > 0) & (gmm.means < upper))
        for shape in shapes:
            assert not np.any(shape.contains(gmm.means)), shape
        covs = gmm.covariances
        np.testing.assert_array_equal(covs, np.swapaxes(covs, 1, 2))
        assert np.linalg.eigvalsh(covs).min() > 0
        assert math.isclose(gmm.weights.sum(), 1.0, abs_tol=1e-12)
        assert gmm.weights.min() > 0


# --- valid by construction, reproducible ------------------------------------------------------


@pytest.mark.parametrize("family", list(SMALL))
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_every_family_generates_valid_scenarios(family: str, seed: int) -> None:
    cfg = generate(family, seed, **SMALL[family])
    _check_valid(cfg)
    assert cfg.name == f"{family}-s{seed}" and cfg.seed == seed
    assert is_solvable(cfg)  # every family's defaults are solvable on the true map


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    flags=st.tuples(st.booleans(), st.booleans(), st.booleans()),
    n_walls=st.integers(1, 3),
)
def test_walls_with_prior_errors_are_valid_and_labelled(seed, flags, n_walls) -> None:
    closed, opened, enclose = flags
    cfg = generate(
        "walls",
        seed,
        width=16.0,
        height=12.0,
        robots=20,
        n_walls=n_walls,
        gaps_per_wall=2,
        gap_width=1.5,
        n_goal=2,
        prior_closed_gap=closed,
        prior_open_gap=opened,
        enclose_goal=enclose,
    )
    _check_valid(cfg)
    label = solvability(cfg)
    assert label.solvable is (not enclose)
    assert len(label.unreachable_goals) == (1 if enclose else 0)
    truth_area = sum(s.area for s in cfg.obstacles.truth)
    prior_area = sum(s.area for s in cfg.obstacles.prior)
    gap_area = 1.5 * 0.5  # one gap of one wall
    ring = truth_area - prior_area - (gap_area if opened else 0) + (gap_area if closed else 0)
    if enclose:  # the ring (3 km outside, 2 km inside), perhaps clipped by the region
        assert 0 < ring <= 3.0**2 - 2.0**2 + 1e-9
    else:
        assert math.isclose(ring, 0.0, abs_tol=1e-9)


@pytest.mark.parametrize("family", list(SMALL))
def test_same_seed_same_scenario_other_seed_another(family: str) -> None:
    a = generate(family, 7, **SMALL[family])
    assert generate(family, 7, **SMALL[family]) == a
    assert scenario_document(family, 7, **SMALL[family]) == scenario_document(
        family, 7, **SMALL[family]
    )
    b = generate(family, 8, **SMALL[family])
    assert b != a
    assert config_to_dict(b)["initial"] != config_to_dict(a)["initial"]


def test_every_family_is_registered_with_documented_parameters() -> None:
    assert set(family_names()) == set(SMALL) == set(FAMILIES)
    for family in family_names():
        params = family_parameters(family)
        names = [p.name for p in params]
        assert {"width", "height", "robots"} <= set(names), family
        assert all(p.doc for p in params), family
        generate(family, 0)  # the defaults fit


# --- family rules --------------------------------------------------------------------------


def test_prior_errors_go_both_ways() -> None:
    base = {"width": 16.0, "height": 12.0, "robots": 20, "gap_width": 1.5, "n_walls": 2}
    plain = generate("walls", 4, **base)
    assert plain.obstacles.truth == plain.obstacles.prior
    closed = generate("walls", 4, prior_closed_gap=True, **base)
    wall_area = sum(s.area for s in closed.obstacles.prior) - sum(
        s.area for s in closed.obstacles.truth
    )
    assert math.isclose(wall_area, 1.5 * 0.5)  # the prior shows one real gap closed
    opened = generate("walls", 4, prior_open_gap=True, **base)
    extra = sum(s.area for s in opened.obstacles.truth) - sum(
        s.area for s in opened.obstacles.prior
    )
    assert math.isclose(extra, 1.5 * 0.5)  # the prior shows a closed gap open


def test_maze_short_cut_wrong_in_the_prior() -> None:
    hidden = generate("maze", 2, **SMALL["maze"], prior_closed_gap=True)
    false = generate("maze", 2, **SMALL["maze"], prior_open_gap=True)
    walls = 3 * 0.5 * 1.5  # one short cut through each of the 3 walls
    hidden_diff = sum(s.area for s in hidden.obstacles.prior) - sum(
        s.area for s in hidden.obstacles.truth
    )
    false_diff = sum(s.area for s in false.obstacles.truth) - sum(
        s.area for s in false.obstacles.prior
    )
    assert math.isclose(hidden_diff, walls) and math.isclose(false_diff, walls)
    assert is_solvable(hidden) and is_solvable(false)
    with pytest.raises(ConfigError, match="at most one of prior_closed_gap and prior_open_gap"):
        generate("maze", 0, prior_closed_gap=True, prior_open_gap=True)


def test_clutter_unknown_fraction_and_clearance() -> None:
    cfg = generate("clutter", 11, n_discs=10, n_polygons=4, unknown_fraction=0.5, clearance=1.0)
    assert len(cfg.obstacles.truth) == 14 and len(cfg.obstacles.prior) == 7
    assert set(cfg.obstacles.prior) <= set(cfg.obstacles.truth)
    kinds = [s.kind for s in cfg.obstacles.truth]
    assert kinds.count("circle") == 10 and kinds.count("polygon") == 4
    # any two discs keep the clearance (to the rounding of 0.01 km)
    circles = [s for s in cfg.obstacles.truth if s.kind == "circle"]
    c = np.array([[s.cx, s.cy, s.r] for s in circles])
    gaps = np.hypot(*(c[:, None, :2] - c[None, :, :2]).transpose(2, 0, 1)) - c[:, 2] - c[:, 2, None]
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min() >= 1.0 - 0.03


def test_goals_are_unequal_and_crowd_scales_phi() -> None:
    cfg = generate("goals", 5)
    assert cfg.initial.n_components == 1 and cfg.goal.n_components == 5
    np.testing.assert_allclose(np.sort(cfg.goal.weights), np.arange(1, 6) / 15, atol=1e-3)
    crowd = generate("crowd", 0)
    assert crowd.robots.count == 3000
    assert crowd.control.rho_robot == crowd_rho_robot(3000) == round(0.1 * math.sqrt(1 / 6), 4)
    assert generate("crowd", 0, robots=400).control.rho_robot == 0.1
    # crossing: each group's goal is on the other side of the field
    cross = generate("crossing", 3)
    starts, goals = cross.initial.means, cross.goal.means
    assert starts[0, 0] < 3 < cross.region.width - 3 < goals[0, 0]
    assert goals[1, 0] < 3 < cross.region.width - 3 < starts[1, 0]


def test_collocation_covariance_follows_the_gap() -> None:
    assert collocation_variance(3.0) == 0.3 and collocation_variance(1.2) == 0.09
    narrow = generate("narrow", 0, gap_width=1.2)
    np.testing.assert_array_equal(narrow.planner.collocation_covariance, 0.09 * np.eye(2))


def test_bad_family_param_and_layout_are_named() -> None:
    with pytest.raises(ConfigError, match=r"unknown scenario family 'wals'.*did you mean 'walls'"):
        generate("wals", 0)
    with pytest.raises(ConfigError, match=r"unknown parameter 'n_disc'.*parameters: .*n_discs"):
        generate("clutter", 0, n_disc=3)
    with pytest.raises(ConfigError, match=r"'walls': parameter n_walls: 9 wall\(s\) do not fit"):
        generate("walls", 0, n_walls=9)
    with pytest.raises(ConfigError, match=r"parameter n_discs: 200 obstacles do not fit"):
        generate("clutter", 0, n_discs=200, n_polygons=0)
    with pytest.raises(ConfigError, match=r"parameter robots: expected int, got 2.5"):
        generate("narrow", 0, robots=2.5)
    with pytest.raises(ConfigError, match="seed must be a non-negative integer"):
        generate("narrow", -1)
    with pytest.raises(ConfigError, match="lane_separation"):
        generate("crossing", 0, lane_separation=2.0)


# --- solvability on the true map ------------------------------------------------------------


def _split(gap: bool, corner: bool = False) -> dict:
    """A 6 x 4 km field cut by a wall at x = 3 (with a 1 km gap if ``gap``), or, with
    ``corner``, two blocks touching only at a corner."""
    if corner:
        truth = [{"rect": [0.0, 0.0, 3.0, 2.0]}, {"rect": [3.0, 2.0, 6.0, 4.0]}]
        starts, goals = [[1.0, 3.0]], [[5.0, 1.0]]
    else:
        truth = [{"rect": [2.75, 0.0, 3.25, 1.5]}, {"rect": [2.75, 2.5 if gap else 1.5, 3.25, 4.0]}]
        starts, goals = [[1.0, 2.0]], [[5.0, 2.0], [1.0, 1.0]]
    cov = [[0.1, 0.0], [0.0, 0.1]]
    return {
        "region": {"width": 6.0, "height": 4.0},
        "initial": {"weights": [1.0], "means": starts, "covariances": [cov]},
        "goal": {
            "weights": [1.0 / len(goals)] * len(goals),
            "means": goals,
            "covariances": [cov] * len(goals),
        },
        "obstacles": {"truth": truth, "prior": []},
        "mapping": {"resolution": 0.1},
        "planner": {"collocation": {"covariance": cov}, "d_th": 2.5},
    }


def test_solvability_label_both_ways_on_a_constructed_case() -> None:
    open_ = solvability(load_config(_split(gap=True)))
    assert open_.solvable and bool(open_) and open_.unreachable_goals == ()
    closed = solvability(load_config(_split(gap=False)))
    assert not closed.solvable and not bool(closed)
    assert closed.unreachable_goals == (0,) and closed.stranded_starts == (0,)
    assert closed.resolution == 0.05
    # 8-connected without corner cutting: two blocks touching at a corner close the way
    assert not is_solvable(load_config(_split(gap=False, corner=True)))
    # the prior does not matter: only the true map counts
    data = _split(gap=False)
    data["obstacles"] = {"truth": [], "prior": data["obstacles"]["truth"]}
    assert is_solvable(load_config(data))


def test_enclosed_goal_is_named() -> None:
    cfg = generate("walls", 9, **SMALL["walls"], enclose_goal=True)
    label = solvability(cfg)
    assert not label.solvable and len(label.unreachable_goals) == 1
    ringed = cfg.goal.means[label.unreachable_goals[0]]
    # the ring: four true walls around that goal, none of them in the prior
    extra = [s for s in cfg.obstacles.truth if s not in cfg.obstacles.prior]
    assert len(extra) >= 3
    for shape in extra:
        x0, y0, x1, y1 = shape.bounds
        assert x0 - 1e-9 <= ringed[0] + 1.5 and x1 + 1e-9 >= ringed[0] - 1.5
        assert y0 - 1e-9 <= ringed[1] + 1.5 and y1 + 1e-9 >= ringed[1] - 1.5
    assert solvability(generate("walls", 9, **SMALL["walls"])).solvable


# --- built-in family scenarios ---------------------------------------------------------------


@pytest.mark.parametrize("name", list(BUILTIN_RECIPES))
def test_builtin_family_scenarios_are_their_recipes(name: str) -> None:
    assert name in builtin_scenarios()
    shipped = resources.files("adoc_cvx").joinpath("scenarios", f"{name}.yaml").read_text()
    assert shipped == builtin_recipe_yaml(name)
    cfg = load_config(name)
    # an enclosed goal is unsolvable by construction; every other recipe is solvable
    assert cfg.name == name and is_solvable(cfg) == (
        not BUILTIN_RECIPES[name].params.get("enclose_goal")
    )


@pytest.mark.parametrize("name", list(BUILTIN_VARIANTS))
def test_builtin_variants_are_their_base_with_the_settings(name: str) -> None:
    """A variant's file is its base scenario with the variant's keys set, nothing else."""
    variant = BUILTIN_VARIANTS[name]
    assert name in builtin_scenarios()
    shipped = resources.files("adoc_cvx").joinpath("scenarios", f"{name}.yaml").read_text()
    assert shipped == builtin_variant_yaml(name)
    mine, base = config_to_dict(load_config(name)), config_to_dict(load_config(variant.base))
    for key, value in variant.settings.items():
        section, leaf = key.split(".")
        assert mine[section][leaf] == value != base[section][leaf]
        base[section][leaf] = value
    base["name"], base["output"]["dir"] = name, f"runs/{name}"
    assert mine == base


def test_builtin_benchmark_scenarios_have_the_promised_sizes() -> None:
    assert load_config("narrow").robots.count == 500
    assert min(s.bounds[3] - s.bounds[1] for s in load_config("narrow").obstacles.truth) > 0
    clutter = load_config("clutter")
    assert (len(clutter.obstacles.truth), len(clutter.obstacles.prior)) == (28, 14)
    goals = load_config("goals")
    assert (goals.region.width, goals.region.height, goals.robots.count) == (30.0, 20.0, 800)
    assert goals.goal.n_components == 5 and goals.initial.n_components == 1
    assert load_config("crowd").robots.count >= 3000
    prior_open = load_config("prior-open")
    assert sum(s.area for s in prior_open.obstacles.truth) > sum(
        s.area for s in prior_open.obstacles.prior
    )
    serpentine = load_config("serpentine")
    assert sum(s.area for s in serpentine.obstacles.prior) > sum(
        s.area for s in serpentine.obstacles.truth
    )


# --- command line ---------------------------------------------------------------------------


def _main(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_cli_writes_a_yaml_that_loads_back_equal(tmp_path, capsys) -> None:
    path = tmp_path / "c.yaml"
    argv = ["scenarios", "--family", "clutter", "--seed", "3", "--param", "n_discs=5"]
    code, _, err = _main(capsys, *argv, "--out", str(path))
    assert code == 0 and str(path) in err
    expected = generate("clutter", 3, n_discs=5)
    assert load_config(path) == expected
    code, out, _ = _main(capsys, *argv)
    assert code == 0 and out == dump_config(expected)


def test_cli_set_changes_the_generated_yaml(tmp_path, capsys) -> None:
    path = tmp_path / "n.yaml"
    code, _, _ = _main(
        capsys,
        "scenarios",
        "--family",
        "narrow",
        "--param",
        "gap_width=1.5",
        "--set",
        "robots.count=17",
        "--set",
        "control.w1=2e1",
        "--out",
        str(path),
    )
    assert code == 0
    cfg = load_config(path)
    assert cfg.robots.count == 17 and cfg.control.w1 == 20.0
    assert cfg.obstacles == generate("narrow", 0, gap_width=1.5).obstacles


@pytest.mark.parametrize(
    ("argv", "fragments"),
    [
        (["--family", "walz"], ["unknown scenario family 'walz'", "families: walls, clutter"]),
        (
            ["--family", "walls", "--param", "n_wals=3"],
            ["unknown parameter 'n_wals'", "did you mean 'n_walls'", "parameters: width"],
        ),
        (["--family", "walls", "--param", "n_walls"], ["--param: expected NAME=VALUE"]),
        (["--family", "walls", "--param", "n_walls=x"], ["parameter n_walls: expected int"]),
        (["--family", "walls", "--set", "robots.cont=3"], ["robots.cont: unknown key"]),
        (["--family", "walls", "--set", "seed.x=3"], ["seed is not a mapping"]),
        (["--param", "n_walls=3"], ["--param need(s) --family"]),
    ],
)
def test_cli_bad_family_or_param_exits_2(capsys, argv, fragments) -> None:
    code, out, err = _main(capsys, "scenarios", *argv)
    assert code == 2 and out == ""
    assert err.startswith("adoc-cvx: ") and "Traceback" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


def test_cli_lists_builtins_then_families(capsys) -> None:
    code, out, _ = _main(capsys, "scenarios")
    assert code == 0
    builtins, families = out.split("\n\n")
    assert [line.split()[0] for line in builtins.splitlines()] == builtin_scenarios()
    for family in family_names():
        assert f"\n  {family} " in families
    assert "n_discs = 20" in families and "prior_open_gap = false" in families


def test_a_generated_scenario_runs() -> None:
    from adoc_cvx.api import run

    cfg = generate("narrow", 0, width=8.0, height=6.0, robots=15, gap_width=1.5, max_steps=15)
    result = run(cfg, solver="emd")
    assert result.metrics["steps"] == 15


def test_the_builtin_suite_is_a_valid_sweep() -> None:
    """``adoc-cvx sweep suite``: the shipped sweep file loads by name and every cell's config
    validates before any work (scenarios x methods x seeds), and it is not a scenario."""
    from adoc_cvx.config import builtin_scenarios
    from adoc_cvx.sweep import load_sweep
    from adoc_cvx.sweep.cells import expand_cells

    spec = load_sweep("suite")
    cells = expand_cells(spec)
    assert len(cells) == (12 + 5) * 4 * 5  # 12 built-ins, 5 family draws; 4 methods; seeds 0-4
    assert "paper" in {c.scenario for c in cells} and "suite" not in builtin_scenarios()


def test_crowd_scales_the_robot_radius_and_phi_together() -> None:
    """Above 500 robots both the body radius and phi shrink as sqrt(500 / N), so phi >= 2r."""
    from adoc_cvx.scenarios._fields import crowd_body_radius, crowd_rho_robot

    assert crowd_body_radius(500) == 0.01 and crowd_rho_robot(500) == 0.1
    for n in (2000, 3000, 100_000):
        assert crowd_body_radius(n) == pytest.approx(0.01 * (500 / n) ** 0.5, abs=1e-5)
        assert crowd_rho_robot(n) >= 2 * crowd_body_radius(n)
    cfg = generate("crowd", 0, robots=3000)
    assert cfg.robots.radius == crowd_body_radius(3000) < 0.01
