r"""Scenario configuration: YAML → one schema generated from the algorithms' parameter
dataclasses → a frozen :class:`ScenarioConfig`.

(The key table is written below, after the implementation settles.)
"""

from adoc_cvx.params import FrozenMapping

from .loading import (
    apf_params,
    config_to_dict,
    dump_config,
    load_config,
    swarm_estimator,
    with_overrides,
)
from .schema import (
    CONTROL_KEYS,
    MAPPER_KINDS,
    PLANNER_METHODS,
    ControlConfig,
    MappingConfig,
    ObstaclesConfig,
    OutputConfig,
    PlannerConfig,
    RobotsConfig,
    ScenarioConfig,
    SensorConfig,
    SuccessConfig,
    TimeConfig,
)
from .yaml_io import builtin_scenarios

__all__ = [
    "ScenarioConfig",
    "RobotsConfig",
    "TimeConfig",
    "ObstaclesConfig",
    "SensorConfig",
    "MappingConfig",
    "PlannerConfig",
    "ControlConfig",
    "SuccessConfig",
    "OutputConfig",
    "FrozenMapping",
    "PLANNER_METHODS",
    "MAPPER_KINDS",
    "CONTROL_KEYS",
    "load_config",
    "builtin_scenarios",
    "config_to_dict",
    "dump_config",
    "with_overrides",
    "apf_params",
    "swarm_estimator",
]
