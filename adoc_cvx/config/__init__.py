r"""Scenario configuration: YAML → one schema generated from the algorithms' parameter
dataclasses → a frozen :class:`ScenarioConfig`.

A scenario is validated once, here, at the edge: :func:`load_config` reads a YAML file, a
built-in scenario name (:func:`builtin_scenarios`) or an already-parsed dict and returns a
:class:`ScenarioConfig`. The configuration is composed of the parameter dataclasses the
algorithms own — :class:`~adoc_cvx.planning.PlannerParams` and
:class:`~adoc_cvx.planning.BaselineParams` (``planner``), :class:`~adoc_cvx.control.APFParams`
(``control``), :class:`~adoc_cvx.mapping.HilbertParams` or
:class:`~adoc_cvx.mapping.GridMapperParams` (``mapping.options``),
:class:`~adoc_cvx.world.SensorParams` (``sensor``),
:class:`~adoc_cvx.planning.SuccessParams` (``success``),
:class:`~adoc_cvx.control.SafetyParams` (``robots.radius``) — plus the sections the configuration
owns (:mod:`adoc_cvx.config.schema`). Each dataclass holds its defaults and checks its own
values; the YAML schema (strict pydantic models rejecting unknown keys) is generated from
their fields (:mod:`adoc_cvx.config.models`), and the dict form (:func:`config_to_dict`) is
derived from them (:mod:`adoc_cvx.config.keys`), so no default or rule is written twice.

A document may hold only its changes to another scenario: its ``base`` key names a built-in
scenario or a YAML file, which it is laid over before validation (:mod:`adoc_cvx.config.bases`).

Every problem found is reported at once in one :class:`~adoc_cvx.exceptions.ConfigError`
whose message has one line per problem, each naming the key path (``planner.d_th``), the
offending value and what is allowed; the list is also available as ``exc.problems`` (tuples
``(path, message)``). Problems come in two rounds: first every unknown or missing key and
wrongly typed value, then (once the structure is valid) every value the dataclasses reject
(a :class:`~adoc_cvx.exceptions.ParameterError` names its fields, mapped here to key paths)
and every rule across sections (:mod:`adoc_cvx.config.validation`).

Keys (units km, h, km/h; covariances km²)
-----------------------------------------
Each entry reads ``key`` = the default an omitted key takes (as YAML), then what it is.
``tests/test_defaults.py`` checks these defaults against the code and README.md.

Scenario, region, robots, time

``name`` = the file stem, else ``custom``
    Scenario name (non-empty).
``seed`` = ``0``
    Seed of the initial positions and the sampled goals (an integer >= 0, or null).
``region.width``, ``region.height`` = required
    :math:`W`, :math:`H` of :math:`\mathcal{W} = [0, W] \times [0, H]`.
``robots.count`` = ``500``
    :math:`N`.
``robots.speed`` = ``5``
    Robot speed :math:`\|u_i\|`.
``robots.radius`` = ``0.01``
    Body radius :math:`r` (>= 0, 0: point robots); no two robots are ever closer than
    :math:`2r` (:mod:`adoc_cvx.control.safety`), and ``control.rho_robot`` must be at least
    :math:`2r`.
``time.dt`` = ``0.01``
    :math:`\Delta t`.
``time.max_steps`` = ``2000``
    :math:`T_f`.
``initial.weights``, ``initial.means``, ``initial.covariances`` = required
    :math:`\wp_0` (Q components).
``goal.weights``, ``goal.means``, ``goal.covariances`` = required
    :math:`\wp_f` (L components).

Obstacles, sensing, mapping

``obstacles.truth`` = ``[]``
    True obstacles, items ``{rect: [x0, y0, x1, y1]}``, ``{circle: [cx, cy, r]}`` or
    ``{polygon: [[x, y], ...]}`` (:func:`adoc_cvx.world.parse_obstacles`).
``obstacles.prior`` = ``[]``
    Obstacles of the prior map (the initial OMF), same items.
``obstacles.events`` = ``[]``
    Changes of the true obstacles: items ``{step: K, add: [shapes]}`` and/or
    ``{step: K, remove: [shapes]}`` (:class:`adoc_cvx.world.ObstacleEvent`), applied after K
    steps, before sensing; ``1 <= K <= time.max_steps``; a removed shape must equal one present
    at step K.
``sensor.radius`` = ``1``
    Field-of-view radius :math:`r`.
``sensor.occlusion`` = ``false``
    Line-of-sight sensing.
``mapping.kind`` = ``hilbert``
    OMF learner: ``hilbert`` or ``grid``.
``mapping.resolution`` = ``0.05``
    Map cell size.
``mapping.options.feature_spacing`` (hilbert) = ``0.25``
    Inducing-point spacing.
``mapping.options.length_scale`` (hilbert) = ``0.25``
    RBF length scale.
``mapping.options.cutoff`` (hilbert) = ``3``
    Features are truncated beyond this many length scales.
``mapping.options.prior_logit`` (hilbert, grid) = ``2``
    Logit of the prior map.
``mapping.options.prior_confidence`` (hilbert, grid) = ``1``
    Trust in the prior map, in (0, 1]: scales ``prior_logit``; the planner's weight of
    never-sensed prior obstacles when it explores.
``mapping.options.regularization`` (hilbert) = ``0.5``
    :math:`\lambda`, precision of the weights' prior.
``mapping.options.newton_iterations`` (hilbert) = ``8``
    Newton iterations per block and round.
``mapping.options.newton_tol`` (hilbert) = ``5``
    Newton stopping tolerance (nats).
``mapping.options.hessian_stride`` (hilbert) = ``2``
    Cell stride of the Newton Hessian.
``mapping.options.max_block`` (hilbert) = ``24``
    Largest block of features a side.
``mapping.options.max_rounds`` (hilbert) = ``3``
    Retraining rounds per update.
``mapping.options.hit_logit`` (grid) = ``2.5``
    Log-odds increment of an occupied observation.
``mapping.options.miss_logit`` (grid) = ``-2.5``
    Log-odds increment of a free observation.
``mapping.options.clamp_logit`` (grid) = ``5``
    Log-odds clamp.

Planner (:class:`~adoc_cvx.planning.PlannerParams`, :class:`~adoc_cvx.planning.BaselineParams`)

``planner.method`` = ``adoc``
    ``adoc``, ``pdf-apf``, ``sapf`` or ``spp``.
``planner.collocation.spacing`` = ``1``
    Spacing of the collocation grid (62).
``planner.collocation.covariance`` = ``[[0.5, 0], [0, 0.5]]``
    :math:`\Sigma` of the collocation components.
``planner.d_th`` = ``4``
    :math:`d_{th}` (45)–(47).
``planner.D`` = ``0.05``
    :math:`D` (52).
``planner.prune`` = ``1e-3``
    Weights below this are dropped (after (44)).
``planner.solver`` = ``CLARABEL``
    Solver of the LP (48), by CVXPY name, or ``emd``.
``planner.solver_options`` = ``{}``
    Passed to the solver.
``planner.feedback`` = ``planned``
    Replan from the ``planned`` or the ``measured`` PDF.
``planner.goal_edge_rule`` = ``interpolated``
    Obstacle cost of edges into :math:`G_f`: ``interpolated`` or ``paper``.
``planner.replan_on_map_change`` = ``true``
    Replan when a map change raises the cost of the segment followed.
``planner.shortest_path_backend`` = ``scipy``
    Cost to go (30): ``networkx`` or ``scipy``.
``planner.pace`` = ``mass_quantile``
    Rule for :math:`T_k`: ``wg``, ``max_pair`` or ``mass_quantile``.
``planner.pace_quantile`` = ``0.5``
    Mass quantile of the ``mass_quantile`` pace.
``planner.pace_max_speedup`` = ``1.5``
    Fastest pair under ``mass_quantile``, in :math:`D` per step.
``planner.fallback_solvers`` = ``[]``
    Solvers tried in order when ``solver`` fails.
``planner.obstacle_mass_bound`` = ``0.05``
    Planned PDFs with more obstacle mass are flagged and logged.
``planner.restart_after_steps`` = ``50``
    Replan from the measured PDF this long after the plan reached :math:`\wp_f` (0: never).
``planner.feedback_tolerance`` = ``0.5``
    Under ``feedback: measured``, re-plan a component from its robots only past this
    detour (km) plus grid and sampling error.
``planner.path_cost`` = ``w2``
    Transport term of edge and move costs: ``w2`` (length) or ``w2_squared`` (the paper).
``planner.tie_break`` = ``0.05``
    :math:`\epsilon` (1/km) of the length cost :math:`W_2 + \epsilon W_2^2`.
``planner.obstacle_weight`` = ``null``
    Factor on the obstacle terms (null: D under ``w2``, 1 under ``w2_squared``).
``planner.scout_fraction`` = ``0.01``
    Share of a component's weight sent to look at a believed obstacle its route goes around.
``planner.spp_resolution`` = ``0.25``
    SPP's coarse grid cell.
``planner.assignment_exact_max`` = ``4000``
    Largest SAPF/SPP goal assignment solved in one block.

Control (:class:`~adoc_cvx.control.APFParams`; ``robots.speed`` and ``time.dt`` fill its
``speed`` and ``dt``)

``control.law`` = ``transport``
    Tracking law: ``transport``, ``apf`` (the paper's (53)–(57)) or ``apf-assisted``.
``control.reassign_every`` = ``1``
    Steps between two robot → component transports (``transport``).
``control.switching_cost`` = ``0.5``
    Cost (km) of leaving the component a robot follows (``transport``).
``control.path_grid`` = ``0.25``
    Cell of the geodesic costs and paths (``transport``).
``control.target_quantile`` = ``0.9``
    Ellipse probability of the per-robot target points (``transport``).
``control.separation`` = ``1.0``
    Weight of the sideways separation steering away from the robots within ``rho_robot``
    that a robot is closing in on (``transport``).
``control.delay_levels`` = ``0.5``
    Delay pricing (off at 0): once ``delay_trigger`` is met the geodesic fields multiply
    each coarse cell's cost by 1 + its measured delay (crossing times) rounded down to a
    multiple of this (``transport``).
``control.delay_trigger`` = ``0.45``
    The share of robots the safety layer held back, averaged over the last 100 steps, from
    which delay pricing runs (0: from the first step; ``transport``).
``control.field_reuse`` = ``true``
    A component whose mean's coarse cell has no distance field yet uses the field of a cell
    one move away that has one (the two differ by at most the move's cost; ``transport``).
``control.gamma`` = ``1``
    :math:`\gamma` (53) (the paper's 0.85 over-fills the heaviest goal components).
``control.rho_obstacle`` = ``0.3``
    :math:`\varrho`, the obstacle influence distance (after (53)).
``control.rho_robot`` = ``0.1``
    :math:`\varphi` (54), the robot-robot influence distance.
``control.w1`` = ``30``
    :math:`w_1` (55), weight of the attraction.
``control.w2`` = ``1``
    :math:`w_2` (55), weight of the repulsion.
``control.kde_bandwidth`` = ``0.25``
    KDE bandwidth of :math:`\tilde\wp_{k+1}`.
``control.density_resolution`` = ``0.1``
    Cell of the density grid of (53).
``control.target_capture_radius`` = ``0.1``
    Radius of a target point's quadratic well.
``control.max_backtracks`` = ``20``
    Halvings of the moving set per step (stop rule).
``control.rho_floor`` = ``1e-3``
    Distances are clipped below this before :math:`1/\rho`.
``control.far_field_fraction`` = ``0.05``
    Far-field rule threshold, of the peak target density (0: off).
``control.far_field_bandwidth`` = ``1``
    Widening of the target components for the far field.
``control.surplus_tolerance`` = ``0.01``
    Surplus rule tolerance (1: off).
``control.far_field_grid`` = ``0.25``
    Cell of the far field's shortest paths (0: straight lines).
``control.clearance_cells`` = ``1``
    Steps are projected against the map dilated by this many cells.

Success and output

``success.fraction`` = ``0.98``
    Arrival rule (all methods): the fraction of robots arrived.
``success.mahalanobis2`` = ``9.2103``
    Squared Mahalanobis radius of a goal component (99 %).
``success.weight_tolerance`` = ``0.02``
    Allowed error of each goal component's share.
``output.dir`` = ``runs/<name>``
    Where a run is written.
``output.figures`` = ``true``
    Write the figures.
``output.animation`` = ``false``
    Write a GIF animation.

Decisions (docs/decisions.md, "config and scenarios"):

* truth key, not true
* YAML 1.2 floats and no duplicate keys
* mixture weights normalised within 1e-6
* where mixture components may be centred
* d_th above the collocation spacing and grids tile the region
* control gains come from APFParams
* errors reported in two rounds
* small scenario uses narrower collocation components
"""

from adoc_cvx.params import FrozenMapping

from .dotted import check_dotted_key, set_dotted
from .loading import (
    apf_params,
    config_to_dict,
    dump_config,
    load_config,
    swarm_estimator,
    tracking_params,
    with_overrides,
)
from .schema import (
    APF_KEYS,
    CONTROL_KEYS,
    MAPPER_KINDS,
    PLANNER_METHODS,
    TRACKING_KEYS,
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
    "APF_KEYS",
    "TRACKING_KEYS",
    "load_config",
    "builtin_scenarios",
    "config_to_dict",
    "dump_config",
    "with_overrides",
    "check_dotted_key",
    "set_dotted",
    "apf_params",
    "tracking_params",
    "swarm_estimator",
]
