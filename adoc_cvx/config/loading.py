"""Loading a scenario (validated once, in two rounds), its dict and YAML forms, and the
parameter objects a run derives from it."""

from __future__ import annotations

import dataclasses
import os
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from adoc_cvx.config.bases import with_base
from adoc_cvx.config.keys import default_of, from_yaml, is_section, key_path, to_yaml
from adoc_cvx.config.models import validate
from adoc_cvx.config.problems import Problems, scan_keys
from adoc_cvx.config.schema import (
    APF_KEYS,
    TRACKING_KEYS,
    ControlConfig,
    MappingConfig,
    ObstaclesConfig,
    PlannerConfig,
    RobotsConfig,
    ScenarioConfig,
    TimeConfig,
)
from adoc_cvx.config.validation import (
    build_gmm,
    build_obstacles,
    check_free,
    check_grids,
    check_identity,
)
from adoc_cvx.config.yaml_io import dump_yaml, read_source
from adoc_cvx.control import APFParams, TrackingParams
from adoc_cvx.exceptions import ConfigError, ParameterError
from adoc_cvx.mapping import MAPPER_PARAMS
from adoc_cvx.planning import SwarmEstimator
from adoc_cvx.world import Region

__all__ = [
    "load_config",
    "config_to_dict",
    "dump_config",
    "with_overrides",
    "apf_params",
    "tracking_params",
    "swarm_estimator",
]

# the sections that need a second section or the region are built by the functions below;
# every other section is built straight from its keys
_SPECIAL_SECTIONS = ("region", "obstacles", "mapping", "control")


def _plain_sections() -> dict[str, type]:
    hints = typing.get_type_hints(ScenarioConfig)
    return {
        f.name: hints[f.name]
        for f in dataclasses.fields(ScenarioConfig)
        if is_section(hints[f.name]) and f.name not in _SPECIAL_SECTIONS
    }


def _as_mapping(raw: Any, origin: str) -> dict[str, Any]:
    problems = Problems()
    if raw is None:
        problems.add("<top level>", "the configuration is empty")
    elif not isinstance(raw, Mapping):
        problems.bad_value("<top level>", raw, "the configuration must be a mapping of keys")
    problems.raise_if_any(origin)
    return dict(raw)


def _build_mapping(values: Mapping[str, Any], problems: Problems) -> MappingConfig | None:
    """The mapping section; its options are checked against the parameters of its kind."""
    kind = default_of(MappingConfig, values, "kind")
    params_class = MAPPER_PARAMS[kind]
    options = validate(
        params_class,
        values.get("options", {}),
        problems,
        prefix=("mapping", "options"),
        unknown=f"mapping.kind {kind!r}",
    )
    params = (
        None if options is None else from_yaml(params_class, options, "mapping.options", problems)
    )
    # with the kind's defaults in place of bad options, the section's own keys are still checked
    mapping = from_yaml(MappingConfig, values, "mapping", problems, params=params or params_class())
    return mapping if params is not None else None


def _build_control(values: Mapping[str, Any], problems: Problems) -> ControlConfig | None:
    """The control section, checked by :class:`~adoc_cvx.control.APFParams` together with
    ``robots.speed`` and ``time.dt``."""
    control = from_yaml(ControlConfig, values.get("control"), "control", problems)
    if control is None:
        return None
    speed = default_of(RobotsConfig, values.get("robots"), "speed")
    dt = default_of(TimeConfig, values.get("time"), "dt")
    failed = False
    for build in (
        lambda: TrackingParams(**_tracking_values(control)),
        lambda: APFParams(**_control_gains(control), speed=speed, dt=dt),
    ):
        try:
            build()
        except ParameterError as exc:
            failed = True
            reported = problems.paths()
            for field, value, rule in exc.issues:
                outside = {"speed": "robots.speed", "dt": "time.dt"}
                path = outside.get(field) or key_path(ControlConfig, field, "control")
                if path not in reported:  # robots.speed and time.dt have their own checks too
                    problems.bad_value(path, value, rule)
    return None if failed else control


def _control_gains(control: Any) -> dict[str, Any]:
    return {name: getattr(control, name) for name in APF_KEYS}


def _tracking_values(control: Any) -> dict[str, Any]:
    return {name: getattr(control, name) for name in TRACKING_KEYS}


def _check_bodies(robots: RobotsConfig | None, control: Any, problems: Problems) -> None:
    """The APF's robot-robot influence distance must reach past the bodies: with
    ``control.rho_robot < 2 * robots.radius`` two robots would touch before repelling."""
    if robots is None or control is None:
        return
    if control.rho_robot < robots.safety.separation:
        problems.bad_value(
            "control.rho_robot",
            control.rho_robot,
            f"must be at least 2 x robots.radius ({robots.safety.separation:g} km, "
            f"robots.radius = {robots.radius:g}): the robot-robot repulsion (54) must act "
            "before two bodies touch",
        )


def _check_grids(values: Mapping[str, Any], region: Region | None, problems: Problems) -> None:
    planner = values.get("planner")
    check_grids(
        problems,
        region,
        resolution=default_of(MappingConfig, values.get("mapping"), "resolution"),
        spacing=default_of(PlannerConfig, planner, "collocation.spacing"),
        d_th=default_of(PlannerConfig, planner, "d_th"),
        failed=problems.paths(),
    )


def _assemble(values: Mapping[str, Any], problems: Problems) -> ScenarioConfig | None:
    """Round 2: every value and cross-section rule, on structurally valid ``values``."""
    name = default_of(ScenarioConfig, values, "name")
    seed = default_of(ScenarioConfig, values, "seed")
    check_identity(name, seed, problems)
    region = from_yaml(Region, values["region"], "region", problems)
    sections = {
        key: from_yaml(cls, values.get(key), key, problems)
        for key, cls in _plain_sections().items()
    }
    sections["mapping"] = _build_mapping(values.get("mapping", {}), problems)
    sections["control"] = _build_control(values, problems)
    _check_bodies(sections["robots"], sections["control"], problems)
    _check_grids(values, region, problems)
    max_steps = default_of(TimeConfig, values.get("time"), "max_steps")
    shapes = build_obstacles(problems, values.get("obstacles", {}), region, max_steps)
    initial = build_gmm(problems, "initial", values["initial"], region)
    goal = build_gmm(problems, "goal", values["goal"], region)
    check_free(problems, {"initial": values["initial"], "goal": values["goal"]}, shapes)
    if len(problems):
        return None
    output = sections["output"]
    if output.dir is None:  # without an explicit output.dir a run goes to runs/<name>
        sections["output"] = dataclasses.replace(output, dir=f"runs/{name}")
    return ScenarioConfig(
        name=name,
        seed=seed,
        region=region,
        initial=initial,
        goal=goal,
        obstacles=ObstaclesConfig(**shapes),
        **sections,
    )


def _build(
    raw: Any, origin: str, default_name: str | None, directory: Path | None = None
) -> ScenarioConfig:
    """Laid over its ``base`` if it names one (:mod:`adoc_cvx.config.bases`; a relative path
    from ``directory``), validate ``raw`` in two rounds (structure: unknown and missing
    keys, types; then values and cross-section rules), reporting every problem of a round
    at once."""
    data, origin = with_base(_as_mapping(raw, origin), origin, directory)
    problems = Problems()
    scan_keys(data, "", problems)
    if default_name is not None and "name" not in data:
        data["name"] = default_name
    values = validate(ScenarioConfig, data, problems)
    problems.raise_if_any(origin)
    config = _assemble(values, problems)
    problems.raise_if_any(origin)
    return config


def load_config(source: str | os.PathLike | Mapping[str, Any]) -> ScenarioConfig:
    """Load and validate a scenario.

    Parameters
    ----------
    source : str, PathLike or mapping
        A path to a YAML file; else a built-in scenario name (see
        :func:`~adoc_cvx.config.builtin_scenarios`, with or without ``.yaml``); or an
        already-parsed mapping (e.g. from :func:`config_to_dict`). An existing file takes
        precedence over a built-in name. A document with a ``base`` key holds only its
        changes to the scenario the key names (:mod:`adoc_cvx.config.bases`; a relative
        path is taken from the document's folder, or from the working directory for a
        mapping).

    Returns
    -------
    ScenarioConfig

    Raises
    ------
    ConfigError
        Listing every problem found, each with its key path, the value and what is allowed;
        for YAML syntax errors the line and column; for a missing file the path tried and the
        built-in scenario names.

    Examples
    --------
    >>> cfg = load_config("paper")
    >>> cfg.robots.count, cfg.planner.d_th, cfg.planner.step_length
    (500, 4.0, 0.05)
    """
    if isinstance(source, Mapping):
        return _build(source, "from a mapping", None)
    if not isinstance(source, str | os.PathLike):
        raise ConfigError(
            f"load_config expects a path, a built-in scenario name or a mapping, "
            f"got {type(source).__name__}"
        )
    raw, origin, default_name = read_source(source)
    path = Path(source)
    return _build(raw, origin, default_name, path.resolve().parent if path.is_file() else None)


def config_to_dict(cfg: ScenarioConfig) -> dict[str, Any]:
    """The configuration as plain YAML-safe types (dicts, lists, str, int, float, bool, None),
    with the YAML key names; ``load_config(config_to_dict(cfg)) == cfg``."""
    return to_yaml(cfg)


def dump_config(cfg: ScenarioConfig) -> str:
    """The configuration as a YAML document (keys in schema order) that
    :func:`load_config` reads back to an equal configuration."""
    return dump_yaml(config_to_dict(cfg))


def with_overrides(
    cfg: ScenarioConfig,
    *,
    method: str | None = None,
    solver: str | None = None,
    robots: int | None = None,
    seed: int | None = None,
    out: str | os.PathLike | None = None,
) -> ScenarioConfig:
    """A copy of ``cfg`` with the CLI overrides applied (``--method --solver --robots --seed
    --out``), validated again; ``None`` leaves a value unchanged.

    Raises
    ------
    ConfigError
        If an override is invalid (e.g. an unknown method or a solver that is not installed).
    """
    data = config_to_dict(cfg)
    if method is not None:
        data["planner"]["method"] = method
    if solver is not None:
        data["planner"]["solver"] = solver
    if robots is not None:
        data["robots"]["count"] = robots
    if seed is not None:
        data["seed"] = seed
    if out is not None:
        data["output"]["dir"] = os.fspath(out)
    return _build(data, "after command-line overrides", None)


def swarm_estimator(cfg: ScenarioConfig) -> SwarmEstimator:
    """The :class:`~adoc_cvx.planning.SwarmEstimator` of a scenario: the robots' distribution
    on its collocation grid and goal components."""
    params = cfg.planner.adoc
    return SwarmEstimator(
        cfg.region.width,
        cfg.region.height,
        spacing=params.collocation_spacing,
        covariance=params.collocation_covariance,
        goal=cfg.goal,
    )


def apf_params(cfg: ScenarioConfig) -> APFParams:
    """The :class:`~adoc_cvx.control.APFParams` of a scenario: its ``control`` gains with
    ``robots.speed`` and ``time.dt``."""
    return APFParams(**_control_gains(cfg.control), speed=cfg.robots.speed, dt=cfg.time.dt)


def tracking_params(cfg: ScenarioConfig) -> TrackingParams:
    """The :class:`~adoc_cvx.control.TrackingParams` of a scenario: ``control.law`` and the
    transport law's parameters."""
    return TrackingParams(**_tracking_values(cfg.control))
