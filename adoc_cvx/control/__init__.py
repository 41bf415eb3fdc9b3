r"""Microscopic control: the artificial potential field (APF) of Section VI-A, eqs. (53)–(57).

Every step each robot ``i`` moves along the negative gradient of a potential

.. math::  U = w_1 \frac{N}{\|\hat\wp^*\|_2^2} U_{att} + w_2 U_{rep},
           \qquad U_{rep} = \sum_i U_{obs}^i + \sum_{i \ne \ell} U_{rob}^{i,\ell},

at the paper's constant speed :math:`\|u_i\| = v` (Section VIII-A), unless the stop rule
below holds, and a step that would enter a cell occupied in the current map :math:`m_k`, or
leave the region, is projected back.

Symbols
-------
===============================================  =========================================
paper                                            code
===============================================  =========================================
:math:`\hat\wp^*_{k+1}` (target PDF)               ``target_pdf`` (a :class:`~adoc_cvx.ot.GMM`)
:math:`\tilde\wp_{k+1}` (KDE of the robots)        ``kde``; bandwidth ``APFParams.kde_bandwidth``
:math:`\gamma`                                     ``APFParams.gamma``
:math:`U_{att}` (53)                               :func:`attraction_potential`
:math:`\rho_i`, :math:`\varrho`                    ``OccupancyGrid.distance_and_gradient``,
                                                   ``APFParams.rho_obstacle``
:math:`U_{obs}^i` (after 53)                       :func:`obstacle_potential`
:math:`\rho_{i,\ell}`, :math:`\varphi`, (54)       :func:`robot_repulsion_potential`,
                                                   ``APFParams.rho_robot``
:math:`w_1, w_2` (55)                              ``APFParams.w1``, ``APFParams.w2``
:math:`u_{k,i}` (57), :math:`\|u_i\| = 5` km/h     ``ControlStep.velocities``, ``APFParams.speed``
===============================================  =========================================

Modules
-------
=====================  ==================================================================
``params``             :class:`APFParams`, :class:`ControlStep`
``density``            :class:`DensityGrid` (decision 1)
``potentials``         the potentials (53)–(56) and their gradients (decisions 1–5)
``projection``         :func:`project_steps` (decision 7)
``rules``              the rules beyond the paper: far field, surplus, deficit, final target
                       (decisions 10–10d)
``controller``         :class:`APFController`: the paper's law with the stop rule (6, 12),
                       the rules and the projection, composed in :meth:`APFController.step`
``transport_law``      :class:`TransportController` (``control.law: transport``, the
                       default): exact robot → component transport, then paths to
                       per-robot quantile points of the components
``geodesic_fields``    :class:`~adoc_cvx.control.geodesic_fields.GeodesicFields`: the
                       transport law's coarse-grid distance fields, line of sight and
                       next path cells
``delays``             :class:`~adoc_cvx.control.delays.DelayMap`: delay pricing, each
                       coarse cell's measured delay that the transport law's fields price
                       (``control.delay_levels``, from ``control.delay_trigger`` on);
                       :class:`~adoc_cvx.control.delays.QueueWatch`: the held-back share
                       that starts it
``laws``               :func:`make_controller`: ``transport``, ``apf`` (the paper's APF,
                       no rules beyond it), ``apf-assisted`` (with them);
                       :func:`law_diagnostics`: what ``metrics.json`` reports of the law
``safety``             :func:`enforce_safety`, :class:`SafetyParams`: robot bodies and
                       swept obstacle checks on any proposed step, by construction (the
                       simulator applies it after the law; decision 14)
=====================  ==================================================================

The docstrings of this package cite the decisions by these numbers ("decision 6").

Decisions (docs/decisions.md, "control"):

1. attraction on a density grid
2. prediction at u = 0
3. attraction scaled by N over the target norm
4. ordered pairs in (56)
5. target points in a quadratic-then-conic well
6. stop rule is descent at the fixed speed
7. projection against the known map
10. far-field rule for stragglers
10b. surplus robots are sent on
10c. far field along shortest paths
10d. final target is filled from inside
11. one map cell of clearance
12. per-robot targets keep constant speed
13. gamma is 1 by default
14. robot bodies and a safety layer (`robots.radius`, `control/safety.py`)
"""

from .controller import APFController
from .density import DensityGrid
from .laws import law_diagnostics, literal_apf_params, make_controller
from .params import APFParams, ControlStep
from .potentials import (
    attraction_gradient,
    attraction_potential,
    obstacle_gradient,
    obstacle_potential,
    robot_repulsion_gradient,
    robot_repulsion_potential,
    target_points_gradient,
    target_points_potential,
)
from .projection import clearance_map, project_steps
from .safety import SafeStep, SafetyParams, conflicting_pairs, enforce_safety
from .transport_law import (
    CONTROL_LAWS,
    TrackingParams,
    TransportController,
    component_capacities,
    quantile_points,
)

__all__ = [
    "APFParams",
    "APFController",
    "ControlStep",
    "DensityGrid",
    "attraction_potential",
    "attraction_gradient",
    "obstacle_potential",
    "obstacle_gradient",
    "robot_repulsion_potential",
    "robot_repulsion_gradient",
    "target_points_potential",
    "target_points_gradient",
    "project_steps",
    "clearance_map",
    "CONTROL_LAWS",
    "TrackingParams",
    "TransportController",
    "component_capacities",
    "quantile_points",
    "make_controller",
    "law_diagnostics",
    "literal_apf_params",
    "SafetyParams",
    "SafeStep",
    "enforce_safety",
    "conflicting_pairs",
]
