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

from ._schema import (
    CONTROL_KEYS,
    PLANNER_METHODS,
    ControlConfig,
    FrozenMapping,
    MappingConfig,
    ObstaclesConfig,
    OutputConfig,
    PlannerConfig,
    RobotsConfig,
    ScenarioConfig,
    SensorConfig,
    SuccessConfig,
    TimeConfig,
    apf_params,
    builtin_scenarios,
    config_to_dict,
    dump_config,
    load_config,
    swarm_estimator,
    with_overrides,
)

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
