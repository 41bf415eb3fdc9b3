r"""Scenario configuration: YAML → pydantic models → plain frozen dataclasses.

A scenario is validated once, here, at the edge: :func:`load_config` reads a YAML file, a
built-in scenario name (:func:`builtin_scenarios`) or an already-parsed dict, checks it with
pydantic models that reject unknown keys, runs the cross-field checks pydantic cannot express
(normalised weights, SPD covariances, components inside the region and outside obstacles,
installed solver, known mapper options, ...), and returns a :class:`ScenarioConfig` made of
plain frozen dataclasses, :class:`~adoc_cvx.gmm.GMM` objects and ``world`` shapes. No pydantic
object leaves this module. Every problem found is reported at once in one
:class:`~adoc_cvx.exceptions.ConfigError` whose message has one line per problem, each naming
the key path (``planner.d_th``), the offending value and what is allowed; the list is also
available as ``exc.problems`` (tuples ``(path, message)``).

YAML keys (units km, h, km/h; defaults are the paper's values, Section VIII)
-------------------------------------------------------------------------------
====================================  ==============================  =====================
key                                   meaning (paper symbol)          default
====================================  ==============================  =====================
``name``                              scenario name                   file stem / "custom"
``seed``                              RNG seed (int >= 0 or null)     0
``region.width``, ``.height``         :math:`W`, :math:`H` of         required
                                      :math:`\mathcal{W}=[0,W]\times[0,H]`
``robots.count``, ``.speed``          :math:`N`, :math:`\|u_i\|`      500, 5
``time.dt``, ``.max_steps``           :math:`\Delta t`, :math:`T_f`   0.01, 2000
``initial``/``goal`` ``.weights``,    :math:`\wp_0` (Q comps.),       required
``.means``, ``.covariances``          :math:`\wp_f` (L comps.)
``obstacles.truth``, ``.prior``       true obstacles, initial OMF     [], []
``sensor.radius``, ``.occlusion``     FOV radius :math:`r`            1, false
``mapping.kind``, ``.resolution``,    OMF learner, cell size          hilbert, 0.05, {}
``.options``
``planner.method``                    adoc | pdf-apf | sapf | spp     adoc
``planner.collocation.spacing``,      eq. (62) grid, :math:`\Sigma`   1, 0.5 I
``.covariance``
``planner.d_th``                      :math:`d_{th}` (45)–(47)        4
``planner.D``                         :math:`D` (52)                  0.05
``planner.prune``                     drop components below           1e-3
``planner.solver``,                   CVXPY solver of LP (48)         CLARABEL, {}
``.solver_options``
``planner.feedback``                  planned | measured              planned
``planner.goal_edge_rule``            interpolated | paper (cost      interpolated
                                      of edges into :math:`G_f`)
``planner.replan_on_map_change``      replan when the OMF changes     true
``planner.shortest_path_backend``     networkx | scipy                networkx
``control.gamma``                     :math:`\gamma` (53)             1.0 (paper 0.85)
``control.rho_obstacle``              :math:`\varrho` (after 53)      0.3
``control.rho_robot``                 :math:`\varphi` (54)            0.1
``control.w1``, ``.w2``               :math:`w_1`, :math:`w_2` (55)   ``APFParams``
``control.kde_bandwidth``             KDE of :math:`\tilde\wp_{k+1}`  ``APFParams``
``control.<other APFParams field>``   controller numerics             ``APFParams``
``success.fraction``,                 arrival rule                    0.95, 9.2103, 0.05
``.mahalanobis2``,
``.weight_tolerance``
``output.dir``, ``.figures``,         where and what to write         runs, true, false
``.animation``
====================================  ==============================  =====================

Obstacle items are ``{rect: [x0, y0, x1, y1]}``, ``{circle: [cx, cy, r]}`` or
``{polygon: [[x, y], ...]}`` (parsed by :func:`adoc_cvx.world.parse_obstacles`).

Decisions (see also ``docs/decisions.md``)
---------------------------------------------------
* The true obstacles live under ``obstacles.truth``, not ``obstacles.true``: YAML 1.1 (what
  PyYAML implements) reads a bare ``true`` key as the boolean ``True``. A ``true:`` key is
  reported with a hint to use ``truth``.
* Numbers such as ``1e-3`` are floats. PyYAML follows YAML 1.1, where a float needs a dot
  (``1.0e-3``) and ``1e-3`` is the *string* "1e-3"; our loader adds the YAML 1.2 float
  forms. Duplicate keys in a mapping are an error (PyYAML silently keeps the last one).
* Mixture weights must be non-negative and sum to 1 within 1e-6 (hand-written decimals such
  as thirds); within that tolerance they are renormalised exactly.
* Components must be centred strictly inside the region; start components outside the prior
  *and* the true obstacles (a robot cannot start inside a solid obstacle, known or not); goal
  components outside both as well.
* ``planner.d_th`` must exceed ``planner.collocation.spacing``: edges need
  :math:`W_2 < d_{th}` (45), and neighbouring collocation components (equal covariances) are
  exactly ``spacing`` apart, so a smaller threshold leaves the roadmap without edges.
* ``control`` defaults are taken from :class:`adoc_cvx.control.APFParams` so that there is
  one source of truth; ``robots.speed`` and ``time.dt`` fill its ``speed`` and ``dt``.
* Problems are reported in two rounds: first every unknown/missing key and wrongly typed
  value, then (once the structure is valid) every value and cross-field problem.
* The built-in ``small`` scenario uses collocation covariance 0.3 I instead of the paper's
  0.5 I so that crossing its wall's gap keeps the obstacle mass well under 0.05.
"""

from __future__ import annotations

import dataclasses
import difflib
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import numpy as np
import yaml
from pydantic import (
    AllowInfNan,
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    create_model,
)

from adoc_cvx.control import APFParams
from adoc_cvx.exceptions import ConfigError
from adoc_cvx.mapping import MAPPER_OPTIONS
from adoc_cvx.ot import GMM, available_solvers, check_solver
from adoc_cvx.planning import SwarmEstimator
from adoc_cvx.world import Circle, Polygon, Rect, Region, Shape, parse_obstacles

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
    "CONTROL_KEYS",
    "load_config",
    "builtin_scenarios",
    "config_to_dict",
    "dump_config",
    "with_overrides",
    "apf_params",
    "swarm_estimator",
]

WEIGHT_TOLERANCE = 1e-6
_EXACT_WEIGHT_TOLERANCE = 1e-9  # GMM's own tolerance: within it the weights are kept as given

# ---------------------------------------------------------------------------------------------
# plain frozen dataclasses handed to the algorithms
# ---------------------------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    """A comparable, array-free image of a config value (for ``__eq__``)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (
            type(value).__name__,
            tuple((f.name, _plain(getattr(value, f.name))) for f in dataclasses.fields(value)),
        )
    if isinstance(value, np.ndarray):
        return ("ndarray", value.shape, value.tolist())
    if isinstance(value, Mapping):
        return ("mapping", tuple(sorted((str(k), _plain(v)) for k, v in value.items())))
    if isinstance(value, list | tuple):
        return tuple(_plain(v) for v in value)
    if isinstance(value, np.generic):
        return value.item()
    return value


class _ConfigBase:
    """Equality by value, arrays included (dataclass ``__eq__`` would compare arrays
    element-wise and fail on ``bool``)."""

    __slots__ = ()

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return _plain(self) == _plain(other)

    __hash__ = None  # type: ignore[assignment]


class FrozenMapping(Mapping):
    """A read-only, picklable mapping (``types.MappingProxyType`` cannot be pickled)."""

    __slots__ = ("_data",)

    def __init__(self, data: Mapping[str, Any] | None = None) -> None:
        object.__setattr__(self, "_data", dict(data or {}))

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        return f"FrozenMapping({self._data!r})"

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("FrozenMapping is read-only")

    def __reduce__(self):
        return (FrozenMapping, (self._data,))

    __hash__ = None  # type: ignore[assignment]


def _freeze(value: Any) -> Any:
    if isinstance(value, Mapping):
        return FrozenMapping({str(k): _freeze(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value


def _thaw(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _thaw(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_thaw(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


@dataclass(frozen=True, eq=False)
class RobotsConfig(_ConfigBase):
    """Swarm size :math:`N` and robot speed :math:`\\|u_i\\|` (km/h)."""

    count: int
    speed: float


@dataclass(frozen=True, eq=False)
class TimeConfig(_ConfigBase):
    """Time step :math:`\\Delta t` (h) and the step budget :math:`T_f`."""

    dt: float
    max_steps: int


@dataclass(frozen=True, eq=False)
class ObstaclesConfig(_ConfigBase):
    """True obstacles (to be discovered) and the prior map's obstacles (known at the start)."""

    truth: tuple[Shape, ...]
    prior: tuple[Shape, ...]


@dataclass(frozen=True, eq=False)
class SensorConfig(_ConfigBase):
    """Range-sensor field of view radius :math:`r` (km) and whether obstacles occlude it."""

    radius: float
    occlusion: bool


@dataclass(frozen=True, eq=False)
class MappingConfig(_ConfigBase):
    """Obstacle-map learner: ``kind`` for :func:`adoc_cvx.mapping.make_mapper`, cell size
    (km) and the mapper's options (defaults of ``MAPPER_OPTIONS[kind]`` merged in)."""

    kind: str
    resolution: float
    options: Mapping[str, Any]


@dataclass(frozen=True, eq=False)
class PlannerConfig(_ConfigBase):
    """Planner settings; ``step_length`` is the paper's :math:`D` (52), ``d_th`` its
    :math:`d_{th}` (45), ``collocation_*`` the grid of eq. (62)."""

    method: str
    collocation_spacing: float
    collocation_covariance: np.ndarray
    d_th: float
    step_length: float
    prune: float
    solver: str
    solver_options: Mapping[str, Any]
    feedback: str
    goal_edge_rule: str
    replan_on_map_change: bool
    shortest_path_backend: str
    pace: str = "mass_quantile"
    pace_quantile: float = 0.5
    pace_max_speedup: float = 1.5
    fallback_solvers: tuple[str, ...] = ()
    obstacle_mass_bound: float = 0.05
    spp_resolution: float = 0.25
    assignment_exact_max: int = 4000
    restart_after_steps: int = 50

    def __post_init__(self) -> None:
        cov = np.array(self.collocation_covariance, dtype=float, copy=True)
        cov.setflags(write=False)
        object.__setattr__(self, "collocation_covariance", cov)


_APF_DEFAULTS = APFParams()

#: Keys of the ``control`` section: the fields of :class:`~adoc_cvx.control.APFParams`
#: except ``speed`` and ``dt`` (which come from ``robots.speed`` and ``time.dt``).
CONTROL_KEYS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(APFParams) if f.name not in ("speed", "dt")
)


def _control_type(name: str) -> type:
    default = getattr(_APF_DEFAULTS, name)
    if isinstance(default, bool):
        return bool
    return int if isinstance(default, int) else float


ControlConfig = dataclasses.make_dataclass(
    "ControlConfig",
    [(name, _control_type(name)) for name in CONTROL_KEYS],
    bases=(_ConfigBase,),
    frozen=True,
    eq=False,
    namespace={
        "__doc__": (
            "APF settings: :math:`\\gamma` (53), :math:`\\varrho` (``rho_obstacle``) and "
            ":math:`\\varphi` (``rho_robot``, 54), :math:`w_1`, :math:`w_2` (55), the KDE "
            "bandwidth (km) of the predicted PDF and the controller's numerical settings.\n\n"
            "Its fields are generated from :class:`adoc_cvx.control.APFParams` (all except "
            "``speed`` and ``dt``), so the two cannot drift apart; see :data:`CONTROL_KEYS`."
        )
    },
)
ControlConfig.__module__ = __name__


@dataclass(frozen=True, eq=False)
class SuccessConfig(_ConfigBase):
    """Arrival rule: a run succeeds when at least ``fraction`` of the robots lie within
    squared Mahalanobis distance ``mahalanobis2`` of some goal component and each
    component's share of arrivals is within ``weight_tolerance`` of its weight.

    The default ellipse is the 99 % one (9.2103, the 0.99 quantile of :math:`\\chi^2_2`), not
    the 95 % one (5.991): with 5.991 and ``fraction = 0.95`` a swarm sampled exactly from the
    goal succeeds only about half the time (its inside fraction averages 0.95), and a settled
    swarm is slightly wider than the goal because of the robot-robot repulsion. See
    ``docs/decisions.md``."""

    fraction: float = 0.95
    mahalanobis2: float = 9.2103
    weight_tolerance: float = 0.05


@dataclass(frozen=True, eq=False)
class OutputConfig(_ConfigBase):
    """Output directory and whether to write figures and a GIF animation."""

    dir: str
    figures: bool
    animation: bool


@dataclass(frozen=True, eq=False)
class ScenarioConfig(_ConfigBase):
    """A validated scenario (see the module docstring for the keys and units)."""

    name: str
    seed: int | None
    region: Region
    robots: RobotsConfig
    time: TimeConfig
    initial: GMM
    goal: GMM
    obstacles: ObstaclesConfig
    sensor: SensorConfig
    mapping: MappingConfig
    planner: PlannerConfig
    control: ControlConfig
    success: SuccessConfig
    output: OutputConfig


# ---------------------------------------------------------------------------------------------
# pydantic schema (private)
# ---------------------------------------------------------------------------------------------

_Float = Annotated[float, Strict(), AllowInfNan(False)]
_Int = Annotated[int, Strict()]
_Bool = Annotated[bool, Strict()]
_Str = Annotated[str, Strict()]
_Point = tuple[_Float, _Float]
_Matrix = tuple[_Point, _Point]

_Method = Literal["adoc", "pdf-apf", "sapf", "spp"]
PLANNER_METHODS: tuple[str, ...] = get_args(_Method)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class _RegionModel(_Model):
    width: _Float
    height: _Float


class _RobotsModel(_Model):
    count: _Int = 500
    speed: _Float = 5.0


class _TimeModel(_Model):
    dt: _Float = 0.01
    max_steps: _Int = 2000


class _GMMModel(_Model):
    weights: list[_Float] = Field(min_length=1)
    means: list[_Point]
    covariances: list[_Matrix]


class _ObstaclesModel(_Model):
    truth: list[dict[_Str, Any]] = Field(default_factory=list)
    prior: list[dict[_Str, Any]] = Field(default_factory=list)


class _SensorModel(_Model):
    radius: _Float = 1.0
    occlusion: _Bool = False


class _MappingModel(_Model):
    kind: Literal["hilbert", "grid"] = "hilbert"
    resolution: _Float = 0.05
    options: dict[_Str, Any] = Field(default_factory=dict)


class _CollocationModel(_Model):
    spacing: _Float = 1.0
    covariance: _Matrix = ((0.5, 0.0), (0.0, 0.5))


class _PlannerModel(_Model):
    method: _Method = "adoc"
    collocation: _CollocationModel = Field(default_factory=_CollocationModel)
    d_th: _Float = 4.0
    D: _Float = 0.05
    prune: _Float = 1e-3
    solver: _Str = "CLARABEL"
    solver_options: dict[_Str, Any] = Field(default_factory=dict)
    feedback: Literal["planned", "measured"] = "planned"
    goal_edge_rule: Literal["interpolated", "paper"] = "interpolated"
    replan_on_map_change: _Bool = True
    shortest_path_backend: Literal["networkx", "scipy"] = "networkx"
    pace: Literal["wg", "max_pair", "mass_quantile"] = "mass_quantile"
    pace_quantile: _Float = 0.5
    pace_max_speedup: _Float = 1.5
    fallback_solvers: list[_Str] = Field(default_factory=list)
    obstacle_mass_bound: _Float = 0.05
    spp_resolution: _Float = 0.25
    assignment_exact_max: _Int = 4000
    restart_after_steps: _Int = 50


_SCHEMA_TYPES = {bool: _Bool, int: _Int, float: _Float}
_ControlModel = create_model(
    "_ControlModel",
    __base__=_Model,
    **{
        name: (_SCHEMA_TYPES[_control_type(name)], getattr(_APF_DEFAULTS, name))
        for name in CONTROL_KEYS
    },
)


class _SuccessModel(_Model):
    fraction: _Float = SuccessConfig.fraction
    mahalanobis2: _Float = SuccessConfig.mahalanobis2
    weight_tolerance: _Float = SuccessConfig.weight_tolerance


class _OutputModel(_Model):
    dir: _Str = "runs"
    figures: _Bool = True
    animation: _Bool = False


class _ScenarioModel(_Model):
    name: _Str = "custom"
    seed: _Int | None = 0
    region: _RegionModel
    robots: _RobotsModel = Field(default_factory=_RobotsModel)
    time: _TimeModel = Field(default_factory=_TimeModel)
    initial: _GMMModel
    goal: _GMMModel
    obstacles: _ObstaclesModel = Field(default_factory=_ObstaclesModel)
    sensor: _SensorModel = Field(default_factory=_SensorModel)
    mapping: _MappingModel = Field(default_factory=_MappingModel)
    planner: _PlannerModel = Field(default_factory=_PlannerModel)
    control: _ControlModel = Field(default_factory=_ControlModel)
    success: _SuccessModel = Field(default_factory=_SuccessModel)
    output: _OutputModel = Field(default_factory=_OutputModel)


# ---------------------------------------------------------------------------------------------
# problem collection and messages
# ---------------------------------------------------------------------------------------------


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _join(path: str, key: Any) -> str:
    if isinstance(key, int) and not isinstance(key, bool):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


def _format_loc(loc: Sequence[Any]) -> str:
    path = ""
    for part in loc:
        path = _join(path, part)
    return path or "<top level>"


class _Problems:
    """Collects ``(path, message)`` pairs; raised together as one ConfigError."""

    def __init__(self) -> None:
        self.items: list[tuple[str, str]] = []

    def __len__(self) -> int:
        return len(self.items)

    def add(self, path: str, message: str) -> None:
        self.items.append((path, message))

    def bad_value(self, path: str, value: Any, allowed: str) -> None:
        self.add(path, f"got {_short(value)}; {allowed}")

    def raise_if_any(self, origin: str) -> None:
        if not self.items:
            return
        n = len(self.items)
        lines = [f"  - {path}: {message}" for path, message in self.items]
        header = f"invalid configuration {origin} ({n} problem{'s' if n > 1 else ''}):"
        exc = ConfigError("\n".join([header, *lines]))
        exc.problems = tuple(self.items)  # type: ignore[attr-defined]
        raise exc


def _scan_keys(value: Any, path: str, problems: _Problems) -> None:
    """Report mapping keys that are not strings (YAML turns bare true/yes/on/1 into bool/int)."""
    if isinstance(value, Mapping):
        for key, sub in value.items():
            if isinstance(key, str):
                _scan_keys(sub, _join(path, key), problems)
                continue
            where = f"{path}.{key}" if path else str(key)
            if key is True and path == "obstacles":
                problems.add(
                    where,
                    "YAML reads the bare key `true:` as the boolean True; give the true "
                    "obstacles under `truth:` instead",
                )
            elif isinstance(key, bool):
                problems.add(
                    where,
                    f"key {key!r} is a boolean: YAML reads bare true/false/yes/no/on/off keys "
                    "as booleans; quote the key or rename it",
                )
            else:
                problems.add(
                    where, f"keys must be strings, got {key!r} ({type(key).__name__}); quote it"
                )
    elif isinstance(value, list | tuple):
        for i, sub in enumerate(value):
            _scan_keys(sub, _join(path, i), problems)


def _model_at(loc: Sequence[Any]) -> type[BaseModel] | None:
    model: type[BaseModel] = _ScenarioModel
    for part in loc:
        if not isinstance(part, str) or part not in model.model_fields:
            return None
        annotation = model.model_fields[part].annotation
        if not (isinstance(annotation, type) and issubclass(annotation, BaseModel)):
            return None
        model = annotation
    return model


def _pydantic_problems(exc: ValidationError, problems: _Problems) -> None:
    for err in exc.errors(include_url=False):
        loc, kind = err["loc"], err["type"]
        if kind == "invalid_key":  # non-string keys, already reported by _scan_keys
            continue
        if kind == "extra_forbidden":
            model = _model_at(loc[:-1])
            allowed = list(model.model_fields) if model is not None else []
            close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            problems.add(
                _format_loc(loc),
                f"unknown key{hint}; allowed keys here: {', '.join(allowed)}",
            )
        elif kind in ("model_type", "model_attributes_type", "dict_type"):
            model = _model_at(loc)
            allowed = f" with keys among: {', '.join(model.model_fields)}" if model else ""
            problems.bad_value(_format_loc(loc), err["input"], f"expected a mapping{allowed}")
        elif kind == "missing":
            if isinstance(loc[-1], int):
                problems.add(_format_loc(loc[:-1]), f"too few entries: {_short(err['input'])}")
            else:
                problems.add(_format_loc(loc), "required key is missing")
        else:
            msg = err["msg"]
            problems.bad_value(_format_loc(loc), err["input"], msg[:1].lower() + msg[1:])


# ---------------------------------------------------------------------------------------------
# YAML reading
# ---------------------------------------------------------------------------------------------


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats (``1e-3``) and duplicate keys rejected."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, yaml.Mark] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:  # unhashable key: let the base class report it
                continue
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    f"found duplicate key {key!r} (first given on line {seen[key].line + 1})",
                    key_node.start_mark,
                )
            seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _parse_yaml(text: str, origin: str) -> Any:
    try:
        return yaml.load(text, Loader=_Loader)  # _Loader is a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        detail = "; ".join(str(part) for part in (exc.context, exc.problem) if part)
        raise ConfigError(f"{origin}: YAML syntax error{where}: {detail}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{origin}: YAML error: {exc}") from exc


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``adoc_cvx/scenarios`` (usable with
    :func:`load_config`)."""
    folder = resources.files("adoc_cvx").joinpath("scenarios")
    return sorted(
        entry.name[: -len(".yaml")]
        for entry in folder.iterdir()
        if entry.is_file() and entry.name.endswith(".yaml")
    )


def _read_source(source: str | os.PathLike) -> tuple[Any, str, str]:
    """(parsed YAML, origin for messages, default scenario name)."""
    path = Path(source)
    if path.is_file():
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"cannot read configuration file {str(path)!r}: {exc}") from exc
        origin = f"in {str(path)!r}"
        return _parse_yaml(text, str(path)), origin, path.stem
    name = str(source)
    stem = name[: -len(".yaml")] if name.endswith(".yaml") else name
    builtins = builtin_scenarios()
    if isinstance(source, str) and stem in builtins:
        resource = resources.files("adoc_cvx").joinpath("scenarios", f"{stem}.yaml")
        text = resource.read_text(encoding="utf-8")
        return _parse_yaml(text, f"built-in scenario {stem!r}"), f"in scenario {stem!r}", stem
    kind = "is a directory, not a YAML file" if path.is_dir() else "does not exist"
    raise ConfigError(
        f"configuration file {name!r} {kind} (looked for {str(path.resolve())!r}) and is not "
        f"a built-in scenario; built-in scenarios: {', '.join(builtins) or '(none)'}"
    )


# ---------------------------------------------------------------------------------------------
# cross-field checks and conversion
# ---------------------------------------------------------------------------------------------


# our own per-key rules for the paper's gains (all reported at once); APFParams then checks
# everything, including its cross-field rules
_CONTROL_RULES: dict[str, tuple[Any, str]] = {
    "gamma": (lambda v: 0 < v <= 1, "must satisfy 0 < gamma <= 1 (53)"),
    "rho_obstacle": (lambda v: v > 0, "must be > 0"),
    "rho_robot": (lambda v: v > 0, "must be > 0"),
    "w1": (lambda v: v > 0, "must be > 0"),
    "w2": (lambda v: v >= 0, "must be >= 0"),
    "kde_bandwidth": (lambda v: v > 0, "must be > 0"),
    "far_field_fraction": (lambda v: 0 <= v < 1, "must be in [0, 1)"),
    "far_field_bandwidth": (lambda v: v > 0, "must be > 0"),
    "far_field_grid": (lambda v: v >= 0, "must be >= 0 (0: straight lines)"),
    "surplus_tolerance": (lambda v: 0 <= v <= 1, "must be in [0, 1] (1 disables the rule)"),
}


def _positive(problems: _Problems, path: str, value: float) -> None:
    if not value > 0:
        problems.bad_value(path, value, "must be > 0")


def _check_divides(
    problems: _Problems, path: str, step: float, size: tuple[float, float], why: str
) -> None:
    """``step`` must fit a whole number of times into the region's width and height."""
    counts = [length / step for length in size]
    if any(abs(c - round(c)) > 1e-6 for c in counts):
        problems.bad_value(
            path,
            step,
            f"must divide region.width ({size[0]:g}) and region.height ({size[1]:g}) a whole "
            f"number of times (got {counts[0]:.6g} x {counts[1]:.6g}); {why}",
        )


def _check_covariances(
    problems: _Problems, path: str, covs: np.ndarray, *, indexed: bool = True
) -> None:
    """Name every component (``path[i]``, or ``path`` if not ``indexed``) that is not
    symmetric positive definite."""
    if covs.shape[0] == 0:
        return
    asym = np.abs(covs - np.swapaxes(covs, 1, 2)).max(axis=(1, 2))
    scale = np.maximum(np.abs(covs).max(axis=(1, 2)), 1.0)
    eig_min = np.linalg.eigvalsh(0.5 * (covs + np.swapaxes(covs, 1, 2)))[:, 0]
    for i in range(covs.shape[0]):
        where = _join(path, i) if indexed else path
        if asym[i] > 1e-9 * scale[i]:
            problems.bad_value(where, covs[i].tolist(), "a covariance must be symmetric")
        elif eig_min[i] <= 0:
            problems.bad_value(
                where,
                covs[i].tolist(),
                f"not positive definite (smallest eigenvalue {eig_min[i]:.3g}); a covariance "
                "must be symmetric positive definite",
            )


def _build_gmm(
    problems: _Problems, path: str, model: _GMMModel, size: tuple[float, float] | None
) -> GMM | None:
    before = len(problems)
    weights = np.asarray(model.weights, dtype=float)
    means = np.asarray(model.means, dtype=float).reshape(-1, 2)
    covs = np.asarray(model.covariances, dtype=float).reshape(-1, 2, 2)
    n = weights.size
    for key, count in (("means", means.shape[0]), ("covariances", covs.shape[0])):
        if count != n:
            problems.add(
                f"{path}.{key}",
                f"has {count} entries but {path}.weights has {n}; give one per component",
            )
    for i in np.flatnonzero(weights < 0):
        problems.bad_value(f"{path}.weights[{i}]", float(weights[i]), "weights must be >= 0")
    total = float(weights.sum())
    if abs(total - 1.0) > WEIGHT_TOLERANCE:
        problems.add(
            f"{path}.weights",
            f"sum to {total!r}; they must sum to 1 (tolerance {WEIGHT_TOLERANCE:g})",
        )
    _check_covariances(problems, f"{path}.covariances", covs)
    if size is not None:
        upper = np.asarray(size)
        outside = ~np.all((means > 0) & (means < upper), axis=1)
        for i in np.flatnonzero(outside):
            problems.bad_value(
                f"{path}.means[{i}]",
                means[i].tolist(),
                f"must lie strictly inside the region (0, {size[0]:g}) x (0, {size[1]:g})",
            )
    if len(problems) > before:
        return None
    return GMM(weights, means, covs, normalize=abs(total - 1.0) > _EXACT_WEIGHT_TOLERANCE)


def _check_free(
    problems: _Problems,
    path: str,
    means: np.ndarray,
    shapes: Sequence[Any],
    obstacles_path: str,
    what: str,
    *,
    skip: np.ndarray | None = None,
) -> np.ndarray:
    """Report every component mean inside one of ``shapes`` (except those in ``skip``);
    return the mask of reported components, shape (n,)."""
    hit = np.zeros(means.shape[0], dtype=bool)
    if not shapes or means.shape[0] == 0:
        return hit
    inside = np.vstack([np.asarray(shape.contains(means), dtype=bool) for shape in shapes]).T
    if skip is not None:
        inside[skip] = False
    for comp, shape_index in zip(*np.nonzero(inside), strict=True):
        if hit[comp]:
            continue  # one message per component
        hit[comp] = True
        problems.bad_value(
            f"{path}.means[{comp}]",
            means[comp].tolist(),
            f"inside obstacle {obstacles_path}[{shape_index}] "
            f"({_short(_shape_to_item(shapes[shape_index]))}); {what}",
        )
    return hit


def _check_mapping_options(problems: _Problems, kind: str, options: Mapping[str, Any]) -> dict:
    allowed = MAPPER_OPTIONS.get(kind, {})
    merged = dict(allowed)
    for key, value in options.items():
        path = f"mapping.options.{key}"
        if key not in allowed:
            problems.add(
                path,
                f"unknown option for mapping.kind {kind!r}; allowed options: "
                f"{', '.join(sorted(allowed)) or '(none)'}",
            )
            continue
        default = allowed[key]
        if isinstance(default, bool):
            ok = isinstance(value, bool)
        elif isinstance(default, int | float):
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if ok and isinstance(default, int) and not isinstance(default, bool):
                ok = isinstance(value, int) or float(value).is_integer()
        elif isinstance(default, str):
            ok = isinstance(value, str)
        else:
            ok = True
        if not ok:
            problems.bad_value(
                path, value, f"expected a {type(default).__name__} like the default {default!r}"
            )
        else:
            merged[key] = type(default)(value) if isinstance(default, int | float) else value
    return merged


def _build(raw: Any, origin: str, default_name: str | None) -> ScenarioConfig:
    problems = _Problems()
    if raw is None:
        problems.add("<top level>", "the configuration is empty")
        problems.raise_if_any(origin)
    if not isinstance(raw, Mapping):
        problems.bad_value("<top level>", raw, "the configuration must be a mapping of keys")
        problems.raise_if_any(origin)
    _scan_keys(raw, "", problems)
    data = dict(raw)
    if default_name is not None and "name" not in data:
        data["name"] = default_name
    try:
        m = _ScenarioModel.model_validate(data)
    except ValidationError as exc:
        _pydantic_problems(exc, problems)
        problems.raise_if_any(origin)
        raise  # pragma: no cover - every pydantic error is reported above
    problems.raise_if_any(origin)

    # scalars
    if m.seed is not None and m.seed < 0:
        problems.bad_value("seed", m.seed, "must be a non-negative integer or null")
    if not m.name.strip():
        problems.bad_value("name", m.name, "must be a non-empty string")
    _positive(problems, "region.width", m.region.width)
    _positive(problems, "region.height", m.region.height)
    if m.robots.count < 1:
        problems.bad_value("robots.count", m.robots.count, "must be >= 1")
    _positive(problems, "robots.speed", m.robots.speed)
    _positive(problems, "time.dt", m.time.dt)
    if m.time.max_steps < 1:
        problems.bad_value("time.max_steps", m.time.max_steps, "must be >= 1")
    _positive(problems, "sensor.radius", m.sensor.radius)
    region_ok = m.region.width > 0 and m.region.height > 0
    short_side = min(m.region.width, m.region.height)
    if not m.mapping.resolution > 0:
        problems.bad_value("mapping.resolution", m.mapping.resolution, "must be > 0")
    elif region_ok and m.mapping.resolution > short_side / 2:
        problems.bad_value(
            "mapping.resolution",
            m.mapping.resolution,
            f"must be at most half the region's shorter side ({short_side / 2:g} km)",
        )
    elif region_ok:
        _check_divides(
            problems,
            "mapping.resolution",
            m.mapping.resolution,
            (m.region.width, m.region.height),
            "the occupancy grids tile the region with whole cells",
        )

    # planner
    pl = m.planner
    spacing = pl.collocation.spacing
    if not spacing > 0:
        problems.bad_value("planner.collocation.spacing", spacing, "must be > 0")
    elif region_ok and spacing > short_side:
        problems.bad_value(
            "planner.collocation.spacing",
            spacing,
            f"must be at most the region's shorter side ({short_side:g} km) so that the "
            "collocation grid (62) has at least one component",
        )
    elif region_ok:
        _check_divides(
            problems,
            "planner.collocation.spacing",
            spacing,
            (m.region.width, m.region.height),
            "the collocation grid (62) tiles the region",
        )
    coll_cov = np.asarray(pl.collocation.covariance, dtype=float)
    _check_covariances(problems, "planner.collocation.covariance", coll_cov[None], indexed=False)
    if not pl.d_th > 0:
        problems.bad_value("planner.d_th", pl.d_th, "must be > 0")
    elif spacing > 0 and pl.d_th <= spacing:
        problems.bad_value(
            "planner.d_th",
            pl.d_th,
            f"must exceed planner.collocation.spacing ({spacing:g}): edges need W2 < d_th "
            "(45) and neighbouring collocation components are `spacing` apart",
        )
    _positive(problems, "planner.D", pl.D)
    if not 0 <= pl.prune < 1:
        problems.bad_value("planner.prune", pl.prune, "must be in [0, 1)")
    try:
        solver = check_solver(pl.solver)
    except ValueError:
        solver = pl.solver
        problems.bad_value(
            "planner.solver",
            pl.solver,
            f"not an installed solver; installed: {', '.join(available_solvers())}",
        )
    fallbacks = []
    for i, name in enumerate(pl.fallback_solvers):
        try:
            fallbacks.append(check_solver(name))
        except ValueError:
            problems.bad_value(
                f"planner.fallback_solvers[{i}]",
                name,
                f"not an installed solver; installed: {', '.join(available_solvers())}",
            )
    _positive(problems, "planner.obstacle_mass_bound", pl.obstacle_mass_bound)
    if not 0 < pl.pace_quantile <= 1:
        problems.bad_value("planner.pace_quantile", pl.pace_quantile, "must lie in (0, 1]")
    if not pl.pace_max_speedup >= 1:
        problems.bad_value("planner.pace_max_speedup", pl.pace_max_speedup, "must be >= 1")
    _positive(problems, "planner.spp_resolution", pl.spp_resolution)
    if pl.restart_after_steps < 0:
        problems.bad_value("planner.restart_after_steps", pl.restart_after_steps, "must be >= 0")
    if pl.assignment_exact_max < 2:
        problems.bad_value("planner.assignment_exact_max", pl.assignment_exact_max, "must be >= 2")

    # control and success
    c = m.control.model_dump()
    before_control = len(problems)
    for key, (rule, allowed) in _CONTROL_RULES.items():
        if key in c and not rule(c[key]):
            problems.bad_value(f"control.{key}", c[key], allowed)
    if len(problems) == before_control and m.robots.speed > 0 and m.time.dt > 0:
        try:
            APFParams(**c, speed=m.robots.speed, dt=m.time.dt)
        except ValueError as exc:  # APFParams raises ConfigError (a ValueError)
            message = str(exc)
            match = re.match(r"APFParams\.(\w+)", message)
            key = match.group(1) if match else ""
            path = {"speed": "robots.speed", "dt": "time.dt"}.get(key, f"control.{key}")
            problems.add(path if match else "control", message)
    s = m.success
    if not 0 < s.fraction <= 1:
        problems.bad_value("success.fraction", s.fraction, "must be in (0, 1]")
    _positive(problems, "success.mahalanobis2", s.mahalanobis2)
    if not 0 <= s.weight_tolerance <= 1:
        problems.bad_value("success.weight_tolerance", s.weight_tolerance, "must be in [0, 1]")
    if not m.output.dir.strip():
        problems.bad_value("output.dir", m.output.dir, "must be a non-empty path")

    mapping_options = _check_mapping_options(problems, m.mapping.kind, m.mapping.options)

    # region, obstacles, mixtures
    size = (m.region.width, m.region.height) if region_ok else None
    region = None
    if region_ok:
        try:
            region = Region(m.region.width, m.region.height)
        except ValueError as exc:
            problems.add("region", str(exc))
    shapes: dict[str, tuple[Any, ...]] = {"truth": (), "prior": ()}
    if region is not None:
        for key in ("truth", "prior"):
            label = f"obstacles.{key}"
            try:
                shapes[key] = tuple(parse_obstacles(getattr(m.obstacles, key), region, label=label))
            except ValueError as exc:  # parse_obstacles raises ConfigError (a ValueError)
                where, sep, rest = str(exc).partition(": ")
                if sep and where.startswith(label):
                    problems.add(where, rest)
                else:
                    problems.add(label, str(exc))
    initial = _build_gmm(problems, "initial", m.initial, size)
    goal = _build_gmm(problems, "goal", m.goal, size)
    for path, model in (("initial", m.initial), ("goal", m.goal)):
        means = np.asarray(model.means, dtype=float).reshape(-1, 2)
        role = "start" if path == "initial" else "goal"
        in_prior = _check_free(
            problems,
            path,
            means,
            shapes["prior"],
            "obstacles.prior",
            f"a {role} component must be centred in known free space",
        )
        _check_free(
            problems,
            path,
            means,
            shapes["truth"],
            "obstacles.truth",
            f"a {role} component must be centred in free space",
            skip=in_prior,
        )
    problems.raise_if_any(origin)

    return ScenarioConfig(
        name=m.name,
        seed=m.seed,
        region=region,
        robots=RobotsConfig(count=m.robots.count, speed=float(m.robots.speed)),
        time=TimeConfig(dt=float(m.time.dt), max_steps=m.time.max_steps),
        initial=initial,
        goal=goal,
        obstacles=ObstaclesConfig(truth=shapes["truth"], prior=shapes["prior"]),
        sensor=SensorConfig(radius=float(m.sensor.radius), occlusion=m.sensor.occlusion),
        mapping=MappingConfig(
            kind=m.mapping.kind,
            resolution=float(m.mapping.resolution),
            options=_freeze(mapping_options),
        ),
        planner=PlannerConfig(
            method=pl.method,
            collocation_spacing=float(spacing),
            collocation_covariance=coll_cov,
            d_th=float(pl.d_th),
            step_length=float(pl.D),
            prune=float(pl.prune),
            solver=solver,
            solver_options=_freeze(pl.solver_options),
            feedback=pl.feedback,
            goal_edge_rule=pl.goal_edge_rule,
            replan_on_map_change=pl.replan_on_map_change,
            shortest_path_backend=pl.shortest_path_backend,
            pace=pl.pace,
            pace_quantile=float(pl.pace_quantile),
            pace_max_speedup=float(pl.pace_max_speedup),
            fallback_solvers=tuple(fallbacks),
            obstacle_mass_bound=float(pl.obstacle_mass_bound),
            spp_resolution=float(pl.spp_resolution),
            assignment_exact_max=int(pl.assignment_exact_max),
            restart_after_steps=int(pl.restart_after_steps),
        ),
        control=ControlConfig(**c),
        success=SuccessConfig(
            fraction=float(s.fraction),
            mahalanobis2=float(s.mahalanobis2),
            weight_tolerance=float(s.weight_tolerance),
        ),
        output=OutputConfig(
            # without an explicit output.dir a run goes to runs/<scenario name>
            dir=m.output.dir if "dir" in m.output.model_fields_set else f"runs/{m.name}",
            figures=m.output.figures,
            animation=m.output.animation,
        ),
    )


# ---------------------------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------------------------


def load_config(source: str | os.PathLike | Mapping[str, Any]) -> ScenarioConfig:
    """Load and validate a scenario.

    Parameters
    ----------
    source : str, PathLike or mapping
        A path to a YAML file; else a built-in scenario name (see :func:`builtin_scenarios`,
        with or without ``.yaml``); or an already-parsed mapping (e.g. from
        :func:`config_to_dict`). An existing file takes precedence over a built-in name.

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
    raw, origin, default_name = _read_source(source)
    return _build(raw, origin, default_name)


def _shape_to_item(shape: Any) -> dict[str, Any]:
    """The YAML item ``{rect: ...}`` / ``{circle: ...}`` / ``{polygon: ...}`` of a shape."""
    if isinstance(shape, Rect):
        return {"rect": [shape.x0, shape.y0, shape.x1, shape.y1]}
    if isinstance(shape, Circle):
        return {"circle": [shape.cx, shape.cy, shape.r]}
    if isinstance(shape, Polygon):
        return {"polygon": [[float(x), float(y)] for x, y in shape.vertices]}
    raise TypeError(f"not an obstacle shape: {shape!r}")


def _gmm_to_dict(gmm: GMM) -> dict[str, Any]:
    return {
        "weights": gmm.weights.tolist(),
        "means": gmm.means.tolist(),
        "covariances": gmm.covariances.tolist(),
    }


def config_to_dict(cfg: ScenarioConfig) -> dict[str, Any]:
    """The configuration as plain YAML-safe types (dicts, lists, str, int, float, bool, None),
    with the YAML key names; ``load_config(config_to_dict(cfg)) == cfg``."""
    pl = cfg.planner
    return {
        "name": cfg.name,
        "seed": cfg.seed,
        "region": {"width": float(cfg.region.width), "height": float(cfg.region.height)},
        "robots": {"count": int(cfg.robots.count), "speed": float(cfg.robots.speed)},
        "time": {"dt": float(cfg.time.dt), "max_steps": int(cfg.time.max_steps)},
        "initial": _gmm_to_dict(cfg.initial),
        "goal": _gmm_to_dict(cfg.goal),
        "obstacles": {
            "truth": [_shape_to_item(shape) for shape in cfg.obstacles.truth],
            "prior": [_shape_to_item(shape) for shape in cfg.obstacles.prior],
        },
        "sensor": {"radius": float(cfg.sensor.radius), "occlusion": bool(cfg.sensor.occlusion)},
        "mapping": {
            "kind": cfg.mapping.kind,
            "resolution": float(cfg.mapping.resolution),
            "options": _thaw(cfg.mapping.options),
        },
        "planner": {
            "method": pl.method,
            "collocation": {
                "spacing": float(pl.collocation_spacing),
                "covariance": np.asarray(pl.collocation_covariance, dtype=float).tolist(),
            },
            "d_th": float(pl.d_th),
            "D": float(pl.step_length),
            "prune": float(pl.prune),
            "solver": pl.solver,
            "solver_options": _thaw(pl.solver_options),
            "feedback": pl.feedback,
            "goal_edge_rule": pl.goal_edge_rule,
            "replan_on_map_change": bool(pl.replan_on_map_change),
            "shortest_path_backend": pl.shortest_path_backend,
            "pace": pl.pace,
            "pace_quantile": float(pl.pace_quantile),
            "pace_max_speedup": float(pl.pace_max_speedup),
            "fallback_solvers": list(pl.fallback_solvers),
            "obstacle_mass_bound": float(pl.obstacle_mass_bound),
            "spp_resolution": float(pl.spp_resolution),
            "assignment_exact_max": int(pl.assignment_exact_max),
            "restart_after_steps": int(pl.restart_after_steps),
        },
        "control": {key: _thaw(getattr(cfg.control, key)) for key in CONTROL_KEYS},
        "success": {
            "fraction": float(cfg.success.fraction),
            "mahalanobis2": float(cfg.success.mahalanobis2),
            "weight_tolerance": float(cfg.success.weight_tolerance),
        },
        "output": {
            "dir": str(cfg.output.dir),
            "figures": bool(cfg.output.figures),
            "animation": bool(cfg.output.animation),
        },
    }


def dump_config(cfg: ScenarioConfig) -> str:
    """The configuration as a YAML document (keys in schema order) that
    :func:`load_config` reads back to an equal configuration."""
    return yaml.safe_dump(config_to_dict(cfg), sort_keys=False, default_flow_style=None)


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
    pc = cfg.planner
    return SwarmEstimator(
        cfg.region.width,
        cfg.region.height,
        spacing=pc.collocation_spacing,
        covariance=pc.collocation_covariance,
        goal=cfg.goal,
    )


def apf_params(cfg: ScenarioConfig) -> APFParams:
    """The :class:`~adoc_cvx.control.APFParams` of a scenario: its ``control`` gains with
    ``robots.speed`` and ``time.dt``."""
    gains = {f.name: getattr(cfg.control, f.name) for f in dataclasses.fields(cfg.control)}
    return dataclasses.replace(_APF_DEFAULTS, speed=cfg.robots.speed, dt=cfg.time.dt, **gains)
