"""The parameter dataclasses: each checks its own values, reports every rejected one at once
with the field names as data, and the configuration maps those fields to key paths."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from adoc_cvx.config import config_to_dict, load_config
from adoc_cvx.control import APFParams
from adoc_cvx.exceptions import ConfigError, ParameterError
from adoc_cvx.mapping import GridMapperParams, HilbertParams, make_mapper
from adoc_cvx.ot import GMM
from adoc_cvx.params import FrozenMapping, freeze, thaw
from adoc_cvx.planning import (
    ADOCPlanner,
    BaselineParams,
    PlannerParams,
    Roadmap,
    SuccessParams,
    collocation_components,
)
from adoc_cvx.world import Region, SensorParams, rasterize


@pytest.mark.parametrize(
    ("cls", "bad", "fields"),
    [
        (
            APFParams,
            {"gamma": 2.0, "w1": 0.0, "max_backtracks": 1.5},
            {"gamma", "w1", "max_backtracks"},
        ),
        (
            PlannerParams,
            {"d_th": -1.0, "step_length": 0.0, "pace": "fast"},
            {"d_th", "step_length", "pace"},
        ),
        (
            BaselineParams,
            {"spp_resolution": 0.0, "assignment_exact_max": 1},
            {"spp_resolution", "assignment_exact_max"},
        ),
        (
            SuccessParams,
            {"fraction": 0.0, "weight_tolerance": 2.0},
            {"fraction", "weight_tolerance"},
        ),
        (SensorParams, {"radius": -1.0, "occlusion": "yes"}, {"radius", "occlusion"}),
        (HilbertParams, {"cutoff": 0.0, "max_rounds": 0}, {"cutoff", "max_rounds"}),
        (GridMapperParams, {"hit_logit": -1.0, "miss_logit": 1.0}, {"hit_logit", "miss_logit"}),
    ],
)
def test_every_rejected_field_is_reported_as_data(cls, bad, fields) -> None:
    with pytest.raises(ParameterError) as info:
        cls(**bad)
    exc = info.value
    assert isinstance(exc, ConfigError) and isinstance(exc, ValueError)
    assert exc.owner == cls.__name__
    assert {field for field, _, _ in exc.issues} == fields
    for field, value, rule in exc.issues:
        assert value == bad[field] and rule
        assert f"{cls.__name__}.{field} {rule}, got {value!r}" in str(exc)
    copy = pickle.loads(pickle.dumps(exc))
    assert copy.issues == exc.issues and str(copy) == str(exc)


def test_cross_field_rules_run_on_valid_fields_only() -> None:
    with pytest.raises(ParameterError) as info:
        APFParams(rho_floor=0.5)
    assert [f for f, _, _ in info.value.issues] == ["rho_floor"]
    assert "below rho_obstacle (0.3)" in info.value.rule
    with pytest.raises(ParameterError) as info:  # rho_robot itself bad: no cross-field noise
        APFParams(rho_robot=-1.0, rho_floor=0.5)
    assert [f for f, _, _ in info.value.issues] == ["rho_robot"]


def test_values_are_normalised() -> None:
    params = PlannerParams(
        solver="clarabel",
        fallback_solvers=["emd"],
        solver_options={"max_iter": 5, "tols": [1, 2]},
        collocation_covariance=[[0.3, 0], [0, 0.3]],
        restart_after_steps=10.0,
    )
    assert params.solver == "CLARABEL" and params.fallback_solvers == ("emd",)
    assert isinstance(params.solver_options, FrozenMapping)
    assert params.solver_options == {"max_iter": 5, "tols": (1, 2)}
    assert thaw(params.solver_options) == {"max_iter": 5, "tols": [1, 2]}
    assert params.collocation_covariance.flags.writeable is False
    assert params.restart_after_steps == 10 and isinstance(params.restart_after_steps, int)
    assert params == dataclasses.replace(params) and params != PlannerParams()
    assert APFParams(clearance_cells=2.0).clearance_cells == 2
    assert freeze({"a": [1, {"b": [2]}]}) == {"a": (1, {"b": (2,)})}
    with pytest.raises(ParameterError, match=r"fallback_solvers\[1\]"):
        PlannerParams(fallback_solvers=["emd", "NOPE"])


@pytest.mark.parametrize(
    ("path", "value", "where"),
    [
        ("planner.D", 0.0, "planner.D: got 0.0; must be > 0"),  # field step_length
        ("planner.collocation.spacing", -1.0, "planner.collocation.spacing: got -1.0"),
        ("planner.fallback_solvers", ["emd", "NOPE"], "planner.fallback_solvers[1]: got 'NOPE'"),
        ("planner.spp_resolution", 0.0, "planner.spp_resolution: got 0.0"),
        ("control.clearance_cells", -1, "control.clearance_cells: got -1; must be >= 0"),
        ("sensor.radius", -1.0, "sensor.radius: got -1.0; must be > 0"),
        ("success.weight_tolerance", 2.0, "success.weight_tolerance: got 2.0"),
        ("region.width", 0.0, "region.width: got 0.0; must be a positive finite number"),
    ],
)
def test_config_names_the_key_path_of_each_field(path, value, where) -> None:
    data = config_to_dict(load_config("small"))
    *parents, last = path.split(".")
    node = data
    for part in parents:
        node = node[part]
    node[last] = value
    with pytest.raises(ConfigError) as info:
        load_config(data)
    assert where in str(info.value)
    assert path in {p.partition("[")[0] for p, _ in info.value.problems}


def test_mapper_options_are_checked_by_the_kind_in_the_config() -> None:
    data = config_to_dict(load_config("small"))
    data["mapping"] = {"kind": "grid", "resolution": 0.1, "options": {"hit_logit": -1.0}}
    with pytest.raises(ConfigError, match=r"mapping\.options\.hit_logit: got -1\.0; must be > 0"):
        load_config(data)
    data["mapping"]["options"] = {"hit_logit": 3.0}
    cfg = load_config(data)
    assert cfg.mapping.params == GridMapperParams(hit_logit=3.0)
    assert dict(cfg.mapping.options) == dataclasses.asdict(GridMapperParams(hit_logit=3.0))


def test_planner_section_reads_through_to_its_parameters() -> None:
    cfg = load_config("small")
    assert isinstance(cfg.planner.adoc, PlannerParams)
    assert isinstance(cfg.planner.baselines, BaselineParams)
    assert cfg.planner.d_th == cfg.planner.adoc.d_th == 2.5
    assert cfg.planner.spp_resolution == cfg.planner.baselines.spp_resolution
    with pytest.raises(AttributeError, match="no_such_field"):
        _ = cfg.planner.no_such_field


def test_planner_takes_the_roadmaps_parameters_and_rejects_others() -> None:
    region = Region(6.0, 4.0)
    means, covs = collocation_components(region)
    goal = GMM([1.0], [[4.5, 2.0]], [np.eye(2) * 0.3])
    params = PlannerParams(d_th=2.5, solver="emd")
    roadmap = Roadmap(means, covs, goal, params)
    assert ADOCPlanner(roadmap, goal).params is params
    with pytest.raises(ValueError, match="must be the roadmap's"):
        ADOCPlanner(roadmap, goal, dataclasses.replace(params, d_th=3.0))
    with pytest.raises(TypeError, match="PlannerParams"):
        Roadmap(means, covs, goal, {"d_th": 2.5})


def test_make_mapper_takes_the_parameters_or_the_options() -> None:
    region = Region(4.0, 4.0)
    truth = prior = rasterize([], region, 0.1)
    by_params = make_mapper(
        "grid", truth=truth, prior=prior, sensor_radius=1.0, params=GridMapperParams(hit_logit=3.0)
    )
    by_options = make_mapper("grid", truth=truth, prior=prior, sensor_radius=1.0, hit_logit=3.0)
    assert by_params.params == by_options.params == GridMapperParams(hit_logit=3.0)
    with pytest.raises(TypeError, match="GridMapperParams"):
        make_mapper("grid", truth=truth, prior=prior, sensor_radius=1.0, params=HilbertParams())
