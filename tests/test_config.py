"""Tests for adoc_cvx.config: the paper scenario's numbers, defaults, round trips, and one
test per class of configuration error (each message names the key path and what is allowed).
"""

from __future__ import annotations

import copy
import dataclasses
import pickle
import textwrap

import numpy as np
import pytest
import yaml

from adoc_cvx.config import (
    PLANNER_METHODS,
    TRACKING_KEYS,
    ControlConfig,
    ScenarioConfig,
    apf_params,
    builtin_scenarios,
    config_to_dict,
    dump_config,
    load_config,
    with_overrides,
)
from adoc_cvx.control import APFParams, TrackingParams
from adoc_cvx.exceptions import ConfigError
from adoc_cvx.mapping import MAPPER_OPTIONS
from adoc_cvx.ot import GMM, available_solvers
from adoc_cvx.world import Circle, Rect, rasterize


def minimal() -> dict:
    """The smallest valid configuration: everything else takes its default."""
    return {
        "region": {"width": 10, "height": 8},
        "initial": {
            "weights": [0.5, 0.5],
            "means": [[1.5, 2.0], [1.5, 6.0]],
            "covariances": [[[0.2, 0.0], [0.0, 0.2]], [[0.3, 0.1], [0.1, 0.2]]],
        },
        "goal": {
            "weights": [1.0],
            "means": [[8.5, 4.0]],
            "covariances": [[[0.3, 0.0], [0.0, 0.3]]],
        },
        "obstacles": {
            "truth": [{"rect": [4.0, 0.0, 5.0, 3.0]}, {"circle": [7.0, 6.0, 0.5]}],
            "prior": [{"rect": [4.0, 0.0, 5.0, 3.0]}],
        },
    }


def with_value(path: str, value) -> dict:
    """minimal() with the value at a dotted path replaced (created if missing)."""
    data = minimal()
    *parents, last = path.split(".")
    node = data
    for key in parents:
        node = node.setdefault(key, {})
    node[last] = value
    return data


def problems_of(source) -> tuple[str, ConfigError]:
    with pytest.raises(ConfigError) as info:
        load_config(source)
    return str(info.value), info.value


def write(tmp_path, text: str, name: str = "scenario.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


# ---------------------------------------------------------------------------------------------
# built-in scenarios
# ---------------------------------------------------------------------------------------------


def test_builtin_scenarios_listed() -> None:
    names = builtin_scenarios()
    assert {"paper", "small"} <= set(names)
    assert names == sorted(names)


def test_paper_scenario_matches_the_paper() -> None:
    cfg = load_config("paper")
    assert isinstance(cfg, ScenarioConfig)
    assert cfg.name == "paper" and cfg.seed == 0
    assert (cfg.region.width, cfg.region.height) == (20.0, 16.0)
    assert (cfg.robots.count, cfg.robots.speed) == (500, 5.0)
    assert (cfg.time.dt, cfg.time.max_steps) == (0.01, 2000)
    assert cfg.sensor.radius == 1.0
    pl = cfg.planner
    assert (pl.method, pl.d_th, pl.step_length, pl.collocation_spacing) == ("adoc", 4.0, 0.05, 1.0)
    np.testing.assert_array_equal(pl.collocation_covariance, 0.5 * np.eye(2))
    assert (cfg.control.gamma, cfg.control.rho_obstacle, cfg.control.rho_robot) == (
        1.0,  # the paper's 0.85 over-fills the heaviest goal components (docs/decisions.md)
        0.3,
        0.1,
    )

    init = cfg.initial
    np.testing.assert_array_equal(init.weights, [0.25] * 4)
    np.testing.assert_array_equal(init.means, [[2, 3], [2, 6.5], [2, 10], [2, 13]])
    np.testing.assert_array_equal(init.covariances, np.tile([[0.4, 0], [0, 0.6]], (4, 1, 1)))
    goal = cfg.goal
    np.testing.assert_array_equal(goal.weights, [0.3, 0.4, 0.3])
    np.testing.assert_array_equal(goal.means, [[18, 3.5], [18, 8], [18, 12.5]])
    np.testing.assert_array_equal(
        goal.covariances,
        [[[0.4, 0], [0, 0.4]], [[0.5, 0.15], [0.15, 0.35]], [[0.4, 0], [0, 0.4]]],
    )

    wall1 = [Rect(7, 0, 8, 2.5), Rect(7, 5, 8, 11), Rect(7, 13.5, 8, 16)]
    wall2 = [Rect(12.5, 0, 13.5, 4), Rect(12.5, 6.5, 13.5, 10), Rect(12.5, 14, 13.5, 16)]
    blocked = Rect(12.5, 10, 13.5, 14)
    circles = [Circle(10, 8, 0.8), Circle(4.5, 8, 0.6), Circle(15.5, 12, 0.7), Circle(10.5, 2, 0.5)]
    spurious = Rect(15.5, 5.5, 16.5, 7)
    assert set(cfg.obstacles.truth) == {*wall1, *wall2, blocked, *circles}
    assert len(cfg.obstacles.truth) == 11
    assert set(cfg.obstacles.prior) == {*wall1, *wall2, spurious}
    assert len(cfg.obstacles.prior) == 7
    # the gaps: wall 1 open at y 2.5-5 and 11-13.5; wall 2 open only at y 4-6.5 in truth,
    # but also (wrongly) at y 10-14 in the prior
    ys = np.linspace(0.05, 15.95, 160)

    def open_rows(shapes, x):
        pts = np.column_stack([np.full_like(ys, x), ys])
        blocked_rows = np.any([s.contains(pts) for s in shapes], axis=0)
        return ys[~blocked_rows]

    gaps1 = open_rows(cfg.obstacles.truth, 7.5)
    assert gaps1.min() > 2.5 and gaps1.max() < 13.5 and not np.any((gaps1 > 5) & (gaps1 < 11))
    gaps2 = open_rows(cfg.obstacles.truth, 13.0)
    assert gaps2.min() > 4.0 and gaps2.max() < 6.5
    gaps2_prior = open_rows(cfg.obstacles.prior, 13.0)
    assert np.any((gaps2_prior > 10) & (gaps2_prior < 14))


def test_paper_defaults_match_the_brief() -> None:
    cfg = load_config("paper")
    pl = cfg.planner
    assert (pl.solver, pl.feedback, pl.goal_edge_rule) == ("CLARABEL", "planned", "interpolated")
    assert pl.replan_on_map_change is True and pl.prune == 1e-3
    assert (cfg.mapping.kind, cfg.mapping.resolution) == ("hilbert", 0.05)
    truth = rasterize(cfg.obstacles.truth, cfg.region, cfg.mapping.resolution)
    assert truth.shape == (320, 400)


def test_small_scenario_is_small_and_has_one_wall_with_a_gap() -> None:
    cfg = load_config("small")
    assert (cfg.region.width, cfg.region.height, cfg.robots.count) == (8.0, 6.0, 60)
    assert cfg.mapping.resolution >= 0.1
    grid = rasterize(cfg.obstacles.truth, cfg.region, cfg.mapping.resolution)
    prior = rasterize(cfg.obstacles.prior, cfg.region, cfg.mapping.resolution)
    # the prior is one wall: every occupied column is blocked except for one gap >= 2 km
    xs, ys = prior.cell_centers()
    wall_cols = np.flatnonzero(prior.occupied.any(axis=0))
    assert 0 < np.ptp(xs[wall_cols]) < 1.0
    for col in wall_cols:
        free = ys[~prior.occupied[:, col]]
        assert free.size and np.allclose(np.diff(free), cfg.mapping.resolution)  # one gap
        assert free.max() - free.min() >= 2.0
    # the circle behind the wall is not in the prior map
    assert (grid.occupied & ~prior.occupied).any()


def test_existing_file_takes_precedence_and_name_defaults_to_stem(tmp_path) -> None:
    path = write(tmp_path, yaml.safe_dump(minimal()), name="my_case.yaml")
    cfg = load_config(path)
    assert cfg.name == "my_case"
    assert load_config(str(path)).name == "my_case"
    assert load_config(minimal()).name == "custom"


# ---------------------------------------------------------------------------------------------
# defaults, dataclasses, round trips
# ---------------------------------------------------------------------------------------------


def test_defaults_are_the_papers_values() -> None:
    cfg = load_config(minimal())
    assert (cfg.robots.count, cfg.robots.speed) == (500, 5.0)
    assert (cfg.time.dt, cfg.time.max_steps) == (0.01, 2000)
    assert (cfg.sensor.radius, cfg.sensor.occlusion) == (1.0, False)
    assert (cfg.mapping.kind, cfg.mapping.resolution) == ("hilbert", 0.05)
    assert dict(cfg.mapping.options) == MAPPER_OPTIONS["hilbert"]
    pl = cfg.planner
    assert (pl.method, pl.d_th, pl.step_length, pl.prune) == ("adoc", 4.0, 0.05, 1e-3)
    assert (pl.collocation_spacing, pl.solver) == (1.0, "CLARABEL")
    np.testing.assert_array_equal(pl.collocation_covariance, [[0.5, 0], [0, 0.5]])
    assert (pl.feedback, pl.goal_edge_rule, pl.shortest_path_backend) == (
        "planned",
        "interpolated",
        "scipy",
    )
    assert pl.replan_on_map_change is True and dict(pl.solver_options) == {}
    apf, tracking = APFParams(), TrackingParams()
    for f in dataclasses.fields(ControlConfig):
        owner = tracking if f.name in TRACKING_KEYS else apf
        assert getattr(cfg.control, f.name) == getattr(owner, f.name), f.name
    assert cfg.control.law == "transport"
    assert (cfg.control.gamma, cfg.control.rho_obstacle, cfg.control.rho_robot) == (1.0, 0.3, 0.1)
    assert (cfg.success.fraction, cfg.success.mahalanobis2, cfg.success.weight_tolerance) == (
        0.98,
        9.2103,
        0.02,
    )
    assert (pl.path_cost, pl.tie_break, pl.obstacle_weight) == ("w2", 0.05, None)
    assert pl.adoc.obstacle_factor == pl.step_length  # a step in an obstacle: one more step
    assert (cfg.output.figures, cfg.output.animation) == (True, False)


def test_control_config_mirrors_apf_params() -> None:
    # one source of truth: every APFParams field except speed/dt is configurable, and every
    # TrackingParams field (the law and the transport law's parameters)
    apf_fields = {f.name for f in dataclasses.fields(APFParams)} - {"speed", "dt"}
    tracking_fields = {f.name for f in dataclasses.fields(TrackingParams)}
    assert {f.name for f in dataclasses.fields(ControlConfig)} == apf_fields | tracking_fields
    cfg = load_config(with_value("control", {"gamma": 0.5, "w1": 7.0}))
    params = apf_params(cfg)
    assert isinstance(params, APFParams)
    assert (params.gamma, params.w1, params.speed, params.dt) == (0.5, 7.0, 5.0, 0.01)


def test_dataclasses_are_frozen_and_plain() -> None:
    cfg = load_config("small")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.robots.count = 3  # type: ignore[misc]
    with pytest.raises(TypeError):
        cfg.planner.solver_options["x"] = 1  # type: ignore[index]
    with pytest.raises(ValueError):
        cfg.planner.collocation_covariance[0, 0] = 1.0
    assert isinstance(cfg.initial, GMM) and isinstance(cfg.goal, GMM)
    # nothing from pydantic leaks out

    def walk(value):
        if dataclasses.is_dataclass(value):
            for f in dataclasses.fields(value):
                walk(getattr(value, f.name))
        assert "pydantic" not in type(value).__module__, type(value)

    walk(cfg)


def test_config_pickles_and_copies() -> None:
    cfg = load_config(with_value("planner.solver_options", {"max_iter": 50, "tols": [1, 2]}))
    assert pickle.loads(pickle.dumps(cfg)) == cfg
    assert copy.deepcopy(cfg) == cfg
    assert dataclasses.replace(cfg, seed=3).seed == 3
    assert cfg.planner.solver_options == {"max_iter": 50, "tols": (1, 2)}


@pytest.mark.parametrize("source", ["paper", "small", "minimal"])
def test_config_to_dict_round_trips(source: str, tmp_path) -> None:
    cfg = load_config(minimal() if source == "minimal" else source)
    data = config_to_dict(cfg)
    # YAML-safe: safe_dump accepts it and reads it back to the same dict
    assert yaml.safe_load(yaml.safe_dump(data)) == data
    assert load_config(data) == cfg
    path = tmp_path / "dumped.yaml"
    path.write_text(dump_config(cfg))
    assert load_config(path) == cfg
    # equality is by value: a changed copy differs
    changed = copy.deepcopy(data)
    changed["planner"]["d_th"] = 3.0
    assert load_config(changed) != cfg


def test_weights_within_tolerance_are_renormalised_and_round_trip() -> None:
    data = with_value("initial.weights", [1 / 3 + 4e-7, 2 / 3])
    cfg = load_config(data)
    assert cfg.initial.weights.sum() == pytest.approx(1.0, abs=1e-15)
    assert load_config(config_to_dict(cfg)) == cfg


def test_yaml_reads_exponent_floats(tmp_path) -> None:
    data = minimal()
    text = yaml.safe_dump(data) + "planner: {prune: 1e-4, D: 5E-2}\n"
    cfg = load_config(write(tmp_path, text))
    assert (cfg.planner.prune, cfg.planner.step_length) == (1e-4, 0.05)


def test_with_overrides_applies_and_revalidates(tmp_path) -> None:
    cfg = load_config("small")
    out = with_overrides(cfg, method="sapf", solver="emd", robots=12, seed=7, out=tmp_path / "o")
    assert (out.planner.method, out.planner.solver, out.robots.count, out.seed) == (
        "sapf",
        "emd",
        12,
        7,
    )
    assert out.output.dir == str(tmp_path / "o")
    before, after = config_to_dict(cfg), config_to_dict(out)
    assert after["goal"] == before["goal"] and out.obstacles == cfg.obstacles
    assert after["planner"]["d_th"] == before["planner"]["d_th"]
    assert with_overrides(cfg) == cfg
    assert with_overrides(cfg, solver="clarabel").planner.solver == "CLARABEL"
    with pytest.raises(ConfigError, match="planner.method"):
        with_overrides(cfg, method="magic")
    with pytest.raises(ConfigError, match="robots.count"):
        with_overrides(cfg, robots=0)


# ---------------------------------------------------------------------------------------------
# errors: one test per class
# ---------------------------------------------------------------------------------------------


def test_unknown_key_names_path_suggests_and_lists_allowed() -> None:
    msg, exc = problems_of(with_value("planner.d_thh", 3.0))
    assert "planner.d_thh: unknown key (did you mean 'd_th'?)" in msg
    assert "allowed keys here: method, collocation, d_th, D, prune" in msg
    msg, _ = problems_of({**minimal(), "robot": {"count": 3}})
    assert "robot: unknown key (did you mean 'robots'?)" in msg
    msg, _ = problems_of(with_value("planner.collocation.spacingg", 1.0))
    assert "planner.collocation.spacingg" in msg and "spacing, covariance" in msg


def test_bare_true_key_gets_truth_hint(tmp_path) -> None:
    text = yaml.safe_dump({k: v for k, v in minimal().items() if k != "obstacles"})
    text += "obstacles:\n  true:\n    - rect: [4, 0, 5, 3]\n"
    msg, exc = problems_of(write(tmp_path, text))
    assert "obstacles.True: YAML reads the bare key `true:` as the boolean True" in msg
    assert "`truth:`" in msg and "boolean" in msg
    # the string key "true" (e.g. quoted, or from a dict) gets a did-you-mean instead
    msg, _ = problems_of(with_value("obstacles", {"true": []}))
    assert "obstacles.true: unknown key (did you mean 'truth'?)" in msg


def test_bad_solver_lists_installed_solvers() -> None:
    msg, _ = problems_of(with_value("planner.solver", "GUROBI_NOT_HERE"))
    assert "planner.solver: got 'GUROBI_NOT_HERE'" in msg
    for name in available_solvers():
        assert name in msg


def test_unknown_method_lists_methods() -> None:
    msg, _ = problems_of(with_value("planner.method", "rrt"))
    assert "planner.method: got 'rrt'" in msg
    for name in PLANNER_METHODS:
        assert repr(name) in msg
    assert set(PLANNER_METHODS) == {"adoc", "pdf-apf", "sapf", "spp"}


def test_unknown_mapper_option_lists_allowed_options() -> None:
    allowed = MAPPER_OPTIONS["hilbert"]
    msg, _ = problems_of(with_value("mapping.options", {"no_such_option": 1}))
    assert "mapping.options.no_such_option: unknown option for mapping.kind 'hilbert'" in msg
    for name in allowed:
        assert name in msg


def test_known_mapper_option_is_merged_and_type_checked() -> None:
    kind, options = next((k, o) for k, o in MAPPER_OPTIONS.items() if o)
    name, default = next(iter(options.items()))
    if isinstance(default, bool):
        value, bad = not default, "yes"
    elif isinstance(default, int | float):
        value, bad = type(default)(default * 2 + 1), "many"
    else:
        pytest.skip(f"first {kind} option {name!r} has a non-scalar default {default!r}")
    cfg = load_config(with_value("mapping", {"kind": kind, "options": {name: value}}))
    assert cfg.mapping.options[name] == value
    assert set(cfg.mapping.options) == set(options)
    msg, _ = problems_of(with_value("mapping", {"kind": kind, "options": {name: bad}}))
    assert f"mapping.options.{name}: got {bad!r}" in msg


def test_covariance_not_spd_names_component() -> None:
    data = minimal()
    data["initial"]["covariances"][1] = [[0.2, 0.3], [0.3, 0.2]]  # eigenvalues 0.5, -0.1
    msg, _ = problems_of(data)
    assert "initial.covariances[1]: got [[0.2, 0.3], [0.3, 0.2]]" in msg
    assert "not positive definite (smallest eigenvalue -0.1)" in msg
    data["initial"]["covariances"][1] = [[0.2, 0.1], [0.0, 0.2]]
    msg, _ = problems_of(data)
    assert "initial.covariances[1]" in msg and "symmetric" in msg
    msg, _ = problems_of(with_value("planner.collocation", {"covariance": [[0.5, 0], [0, 0]]}))
    assert "planner.collocation.covariance: got [[0.5, 0.0], [0.0, 0.0]]" in msg


def test_weights_must_be_normalised_and_non_negative() -> None:
    msg, _ = problems_of(with_value("goal.weights", [0.9]))
    assert "goal.weights: sum to 0.9; they must sum to 1 (tolerance 1e-06)" in msg
    data = minimal()
    data["initial"]["weights"] = [1.5, -0.5]
    msg, _ = problems_of(data)
    assert "initial.weights[1]: got -0.5; weights must be >= 0" in msg


def test_component_counts_must_match() -> None:
    data = minimal()
    data["initial"]["weights"] = [0.25, 0.25, 0.5]
    msg, _ = problems_of(data)
    assert "initial.means: has 2 entries but initial.weights has 3" in msg
    assert "initial.covariances: has 2 entries but initial.weights has 3" in msg
    data = minimal()
    data["goal"]["means"] = [[8.5, 4.0, 1.0]]
    msg, _ = problems_of(data)
    assert "goal.means[0]" in msg and "at most 2 items" in msg


def test_means_outside_region() -> None:
    data = minimal()
    data["goal"]["means"] = [[10.5, 4.0]]
    msg, _ = problems_of(data)
    assert "goal.means[0]: got [10.5, 4.0]; must lie strictly inside the region" in msg


def test_start_inside_prior_obstacle() -> None:
    data = minimal()
    data["initial"]["means"][0] = [4.5, 1.0]
    msg, exc = problems_of(data)
    assert "initial.means[0]: got [4.5, 1.0]; inside obstacle obstacles.prior[0]" in msg
    assert "{'rect': [4.0, 0.0, 5.0, 3.0]}" in msg
    assert "known free space" in msg
    # the rectangle is in the truth as well, but each component is reported once
    assert [path for path, _ in exc.problems] == ["initial.means[0]"]


def test_goal_inside_true_obstacle_only() -> None:
    data = minimal()
    data["goal"]["means"] = [[7.1, 6.1]]  # inside the circle that the prior does not know
    msg, exc = problems_of(data)
    assert "goal.means[0]: got [7.1, 6.1]; inside obstacle obstacles.truth[1]" in msg
    assert "obstacles.prior" not in msg
    assert len(exc.problems) == 1


def test_obstacle_outside_region_names_item() -> None:
    data = minimal()
    data["obstacles"]["truth"].append({"rect": [9.0, 7.0, 11.0, 8.0]})
    msg, _ = problems_of(data)
    assert "obstacles.truth[2] (rect): must lie inside the region" in msg


@pytest.mark.parametrize(
    ("path", "value", "fragment"),
    [
        ("robots.count", 0, "must be >= 1"),
        ("robots.speed", -5.0, "must be > 0"),
        ("time.dt", 0.0, "must be > 0"),
        ("time.max_steps", 0, "must be >= 1"),
        ("sensor.radius", 0, "must be > 0"),
        ("planner.d_th", -1.0, "must be > 0"),
        ("planner.d_th", 1.0, "must exceed planner.collocation.spacing (1)"),
        ("planner.D", 0.0, "must be > 0"),
        ("planner.prune", 1.0, "must be in [0, 1)"),
        ("planner.pace_quantile", 0.0, "must lie in (0, 1]"),
        ("planner.pace_max_speedup", 0.9, "must be >= 1"),
        ("control.surplus_tolerance", 1.5, "must be in [0, 1]"),
        ("control.far_field_grid", -0.25, "must be >= 0"),
        ("control.gamma", 1.2, "0 < gamma <= 1"),
        ("control.gamma", 0.0, "0 < gamma <= 1"),
        ("control.rho_obstacle", 0.0, "must be > 0"),
        ("success.fraction", 1.5, "must be in (0, 1]"),
        ("mapping.resolution", 0.03, "whole number of times"),
        ("seed", -1, "non-negative"),
    ],
)
def test_range_checks_name_path_value_and_rule(path: str, value, fragment: str) -> None:
    msg, exc = problems_of(with_value(path, value))
    assert f"{path}: got {value!r}" in msg
    assert fragment in msg


def test_cross_field_control_rule_from_apf_params() -> None:
    msg, _ = problems_of(with_value("control", {"kde_bandwidth": 0.05, "density_resolution": 0.1}))
    assert "control.kde_bandwidth" in msg and "density_resolution" in msg


@pytest.mark.parametrize(
    ("path", "value", "fragment"),
    [
        ("robots.count", 500.5, "valid integer"),
        ("robots.count", True, "valid integer"),
        ("planner.d_th", "four", "valid number"),
        ("planner.replan_on_map_change", "yes", "valid boolean"),
        ("control.gamma", float("nan"), "finite number"),
        ("planner.feedback", "closed", "'planned' or 'measured'"),
    ],
)
def test_type_errors_name_path_and_value(path: str, value, fragment: str) -> None:
    msg, _ = problems_of(with_value(path, value))
    assert f"{path}: got {value!r}" in msg
    assert fragment in msg


def test_all_problems_reported_at_once() -> None:
    data = with_value("planner.d_th", -1.0)
    data["robots"] = {"count": 0}
    data["goal"]["weights"] = [0.5]
    msg, exc = problems_of(data)
    paths = [path for path, _ in exc.problems]
    assert {"planner.d_th", "robots.count", "goal.weights"} <= set(paths)
    assert msg.startswith(f"invalid configuration from a mapping ({len(paths)} problems):")
    assert len(msg.splitlines()) == len(paths) + 1


def test_section_that_is_not_a_mapping() -> None:
    msg, _ = problems_of(with_value("sensor", 5))
    assert "sensor: got 5; expected a mapping with keys among: radius, occlusion" in msg
    assert "_SensorModel" not in msg


def test_missing_required_keys() -> None:
    data = minimal()
    del data["goal"]
    del data["region"]["height"]
    msg, _ = problems_of(data)
    assert "goal: required key is missing" in msg
    assert "region.height: required key is missing" in msg


def test_yaml_syntax_error_has_line_and_column(tmp_path) -> None:
    path = write(
        tmp_path,
        """\
        name: broken
        region: {width: 10, height: 8
        robots: {count: 3}
        """,
    )
    msg, _ = problems_of(path)
    assert str(path) in msg and "YAML syntax error at line 3, column 7" in msg


def test_yaml_duplicate_key_is_an_error(tmp_path) -> None:
    text = yaml.safe_dump(minimal()) + "region: {width: 12, height: 8}\n"
    msg, _ = problems_of(write(tmp_path, text))
    assert "duplicate key 'region'" in msg and "line" in msg


def test_missing_file_names_path_and_builtins(tmp_path) -> None:
    missing = tmp_path / "nope.yaml"
    msg, _ = problems_of(missing)
    assert str(missing) in msg and "does not exist" in msg
    for name in builtin_scenarios():
        assert name in msg
    msg, _ = problems_of("papre")
    assert "'papre'" in msg and "paper" in msg


def test_empty_file_and_non_mapping_top_level(tmp_path) -> None:
    msg, _ = problems_of(write(tmp_path, ""))
    assert "empty" in msg
    msg, _ = problems_of(write(tmp_path, "- 1\n- 2\n"))
    assert "must be a mapping" in msg
