"""The scenario's dataclasses: a :class:`ScenarioConfig` composed of the algorithms' own
parameter dataclasses and a few sections the configuration owns (robots, time, obstacles,
mapping, planner method, output).

The YAML schema, the defaults of omitted keys and the dict form are all derived from these
classes (see :mod:`adoc_cvx.config.keys`): a field's YAML key is its name unless its
metadata says otherwise (:func:`adoc_cvx.params.option`).
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from typing import Any, Literal, get_args

from adoc_cvx.control import APFParams, SafetyParams, TrackingParams
from adoc_cvx.mapping import MAPPER_PARAMS, GridMapperParams, HilbertParams
from adoc_cvx.ot import GMM
from adoc_cvx.params import Checks, FrozenMapping, ValueEquality, option
from adoc_cvx.planning import BaselineParams, PlannerParams, SuccessParams
from adoc_cvx.world import ObstacleEvent, Region, SensorParams, Shape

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
    "PLANNER_METHODS",
    "MAPPER_KINDS",
    "CONTROL_KEYS",
    "APF_KEYS",
    "TRACKING_KEYS",
]

PlannerMethod = Literal["adoc", "pdf-apf", "sapf", "spp"]
MapperKind = Literal["hilbert", "grid"]

#: The values of ``planner.method`` (the methods of :mod:`adoc_cvx.methods`).
PLANNER_METHODS: tuple[str, ...] = get_args(PlannerMethod)
#: The values of ``mapping.kind`` (:data:`adoc_cvx.mapping.MAPPER_PARAMS`).
MAPPER_KINDS: tuple[str, ...] = get_args(MapperKind)
if set(MAPPER_KINDS) != set(MAPPER_PARAMS):  # pragma: no cover - a guard for contributors
    raise ImportError(f"mapping.kind {MAPPER_KINDS} must list the mappers {tuple(MAPPER_PARAMS)}")

#: Keys of the ``control`` section owned by :class:`~adoc_cvx.control.TrackingParams` (the
#: law and the transport law's parameters) ...
TRACKING_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(TrackingParams))
#: ... and by :class:`~adoc_cvx.control.APFParams`, except ``speed`` and ``dt`` (which come
#: from ``robots.speed`` and ``time.dt``).
APF_KEYS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(APFParams) if f.name not in ("speed", "dt")
)
#: Keys of the ``control`` section.
CONTROL_KEYS: tuple[str, ...] = TRACKING_KEYS + APF_KEYS

#: The sensor section is the sensor's own parameters.
SensorConfig = SensorParams
#: The success section is the arrival rule's own parameters.
SuccessConfig = SuccessParams


@dataclass(frozen=True, eq=False)
class RobotsConfig(ValueEquality):
    """Swarm size :math:`N` (>= 1), robot speed :math:`\\|u_i\\|` (km/h, > 0) and the
    bodies: :class:`~adoc_cvx.control.SafetyParams` (``safety``), whose ``radius`` is the
    YAML key ``robots.radius`` and reads through as ``cfg.robots.radius``."""

    count: int = 500
    speed: float = 5.0
    safety: SafetyParams = option(default_factory=SafetyParams, flatten=True)

    def __post_init__(self) -> None:
        check = Checks(self)
        check.integer("count", rule="must be >= 1", test=lambda v: v >= 1)
        check.number("speed", rule="must be > 0", test=lambda v: v > 0)
        check.require("safety", isinstance(self.safety, SafetyParams), "must be a SafetyParams")
        check.done()

    @property
    def radius(self) -> float:
        """Body radius (km), ``safety.radius``."""
        return self.safety.radius


@dataclass(frozen=True, eq=False)
class TimeConfig(ValueEquality):
    """Time step :math:`\\Delta t` (h, > 0) and the step budget :math:`T_f` (>= 1)."""

    dt: float = 0.01
    max_steps: int = 2000

    def __post_init__(self) -> None:
        check = Checks(self)
        check.number("dt", rule="must be > 0", test=lambda v: v > 0)
        check.integer("max_steps", rule="must be >= 1", test=lambda v: v >= 1)
        check.done()


@dataclass(frozen=True, eq=False)
class ObstaclesConfig(ValueEquality):
    """True obstacles (to be discovered), the prior map's obstacles (known at the start) and
    the events that change the true obstacles during a run
    (:class:`~adoc_cvx.world.ObstacleEvent`)."""

    truth: tuple[Shape, ...] = ()
    prior: tuple[Shape, ...] = ()
    events: tuple[ObstacleEvent, ...] = ()


@dataclass(frozen=True, eq=False)
class MappingConfig(ValueEquality):
    """Obstacle-map learner: ``kind`` for :func:`adoc_cvx.mapping.make_mapper`, cell size
    (km, > 0) and the mapper's parameters (YAML ``mapping.options``), a
    :class:`~adoc_cvx.mapping.HilbertParams` or :class:`~adoc_cvx.mapping.GridMapperParams`
    as ``kind`` says."""

    kind: MapperKind = "hilbert"
    resolution: float = 0.05
    params: HilbertParams | GridMapperParams = option(default_factory=HilbertParams, key="options")

    def __post_init__(self) -> None:
        check = Checks(self)
        check.number("resolution", rule="must be > 0", test=lambda v: v > 0)
        if check.one_of("kind", MAPPER_KINDS):
            expected = MAPPER_PARAMS[self.kind]
            check.require(
                "params", isinstance(self.params, expected), f"must be a {expected.__name__}"
            )
        check.done()

    @property
    def options(self) -> FrozenMapping:
        """The mapper's options by name (``make_mapper(kind, ..., **options)``)."""
        return FrozenMapping(dataclasses.asdict(self.params))


@dataclass(frozen=True, eq=False)
class PlannerConfig(ValueEquality):
    """The method and the planners' parameters: ``adoc`` (:class:`~adoc_cvx.planning.PlannerParams`)
    and ``baselines`` (:class:`~adoc_cvx.planning.BaselineParams`), whose keys sit directly
    in the YAML ``planner`` section.

    Their fields read through: ``cfg.planner.d_th`` is ``cfg.planner.adoc.d_th``,
    ``cfg.planner.spp_resolution`` is ``cfg.planner.baselines.spp_resolution``.
    """

    method: PlannerMethod = "adoc"
    adoc: PlannerParams = option(default_factory=PlannerParams, flatten=True)
    baselines: BaselineParams = option(default_factory=BaselineParams, flatten=True)

    def __post_init__(self) -> None:
        check = Checks(self)
        check.one_of("method", PLANNER_METHODS)
        check.require("adoc", isinstance(self.adoc, PlannerParams), "must be a PlannerParams")
        check.require(
            "baselines", isinstance(self.baselines, BaselineParams), "must be a BaselineParams"
        )
        check.done()

    def __getattr__(self, name: str) -> Any:
        if not name.startswith("_"):
            for part in ("adoc", "baselines"):
                params = self.__dict__.get(part)
                if params is not None and name in _field_names(type(params)):
                    return getattr(params, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")


def _field_names(cls: type) -> frozenset[str]:
    return frozenset(f.name for f in dataclasses.fields(cls))


ControlConfig = dataclasses.make_dataclass(
    "ControlConfig",
    [
        (f.name, typing.get_type_hints(cls)[f.name], dataclasses.field(default=f.default))
        for cls in (TrackingParams, APFParams)
        for f in dataclasses.fields(cls)
        if f.name in CONTROL_KEYS
    ],
    bases=(ValueEquality,),
    frozen=True,
    eq=False,
    namespace={
        "__doc__": (
            "The tracking law (``law``, :class:`adoc_cvx.control.TrackingParams`) and the "
            "APF settings: :math:`\\gamma` (53), :math:`\\varrho` (``rho_obstacle``) and "
            ":math:`\\varphi` (``rho_robot``, 54), :math:`w_1`, :math:`w_2` (55), the KDE "
            "bandwidth (km) of the predicted PDF and the controller's numerical settings.\n\n"
            "Its fields and defaults are generated from :class:`adoc_cvx.control.TrackingParams` "
            "and :class:`adoc_cvx.control.APFParams` (all except ``speed`` and ``dt``), so they "
            "cannot drift apart; its values are checked by those classes (see "
            ":func:`adoc_cvx.config.apf_params`, :func:`adoc_cvx.config.tracking_params`)."
        )
    },
)
ControlConfig.__module__ = __name__


@dataclass(frozen=True, eq=False)
class OutputConfig(ValueEquality):
    """Output directory (None: ``runs/<scenario name>``, which :func:`load_config` fills in)
    and whether to write figures and a GIF animation."""

    dir: str | None = None
    figures: bool = True
    animation: bool = False

    def __post_init__(self) -> None:
        check = Checks(self)
        if self.dir is not None:
            check.require(
                "dir",
                isinstance(self.dir, str) and bool(self.dir.strip()),
                "must be a non-empty path",
            )
        check.flag("figures", "animation")
        check.done()


@dataclass(frozen=True, eq=False, kw_only=True)
class ScenarioConfig(ValueEquality):
    """A validated scenario (see :mod:`adoc_cvx.config` for the keys and units), made by
    :func:`~adoc_cvx.config.load_config`, which also checks ``name`` (non-empty) and
    ``seed`` (an integer >= 0 or None)."""

    name: str = "custom"
    seed: int | None = 0
    region: Region
    robots: RobotsConfig = option(default_factory=RobotsConfig)
    time: TimeConfig = option(default_factory=TimeConfig)
    initial: GMM
    goal: GMM
    obstacles: ObstaclesConfig = option(default_factory=ObstaclesConfig)
    sensor: SensorParams = option(default_factory=SensorParams)
    mapping: MappingConfig = option(default_factory=MappingConfig)
    planner: PlannerConfig = option(default_factory=PlannerConfig)
    control: ControlConfig = option(default_factory=ControlConfig)  # type: ignore[valid-type]
    success: SuccessParams = option(default_factory=SuccessParams)
    output: OutputConfig = option(default_factory=OutputConfig)
