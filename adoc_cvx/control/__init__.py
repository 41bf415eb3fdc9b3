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
``safety``             :func:`enforce_safety`, :class:`SafetyParams`: robot bodies and
                       swept obstacle checks on any proposed step, by construction (the
                       simulator applies it after the law; decision 14)
=====================  ==================================================================

Decisions (also in ``docs/decisions.md``)
----------------------------------------------------
1. **Attraction gradient on a grid.** With :math:`\tilde\wp = \frac1N\sum_j K_h(x - y_j)`,
   :math:`\partial U_{att}/\partial y_i = -\frac{2\gamma}{N}\nabla(K_h * r)(y_i)` with
   :math:`r = \hat\wp^* - \gamma\tilde\wp`. On a :class:`DensityGrid` the robots are deposited
   with triangular-shaped-cloud (quadratic B-spline) weights, :math:`K_h` is
   ``scipy.ndimage.gaussian_filter`` with zero padding (a symmetric operator ``G``; the
   integral (53) is over the region only) whose variance is reduced by the spline's
   :math:`res^2/4` so that the net kernel has variance :math:`h^2`, the target is sampled at
   the cell centres, and :math:`U^{grid}_{att} = \Delta A\sum_c (a_c - \gamma\tilde\wp_c)^2`.
   Its exact gradient is :math:`-\frac{2\gamma}{N}\nabla\overline{G r}(y_i)`, the gradient of
   the spline interpolant of ``G r`` (the adjoint of the deposit): the controller descends
   exactly the potential :func:`attraction_potential` reports (finite differences agree to
   round-off), the force is continuous in the positions, and it matches the continuum closed
   form to < 1 % at res = 0.1 km, h = 0.25 km (bilinear weights were first order: 5–7 %).
   The grid potential keeps each robot's self-energy; its sub-cell variation adds a force of
   relative size O(res / (h^2 N)). Cost per step O(N + cells); nothing is N x N.
2. **Prediction** :math:`x_{k+1} = x_k + u_k\Delta t` **enters at** :math:`u_k = 0`.
   :math:`\partial U/\partial u_i = \Delta t\,\partial U/\partial x_{k+1,i}`, evaluated at
   :math:`u = 0`, i.e. at the current positions: (57) is one gradient step on
   :math:`U(X_k + U_k\Delta t)` from :math:`U_k = 0`. :math:`U` is non-convex, so a fixed
   point :math:`u = -\partial U/\partial u(u)` need not exist or be unique, and the speed
   rule only keeps the direction anyway. The same holds for (54) (predicted positions) and,
   although the paper writes :math:`U_{obs}^i` at :math:`x_{k,i}` (which literally makes
   :math:`\partial U_{obs}/\partial u = 0`), we evaluate the obstacle term at the predicted
   position too, so obstacles do repel.
3. **Scaling of the attraction.** :math:`U_{att}` is an O(1) functional whose gradient per
   robot is O(1/N), and its size scales with the target's density level, while
   :math:`U_{rep}` is a sum over robots. We weight :math:`U_{att}` by
   :math:`N / \|\hat\wp^*\|_2^2` (with :math:`\|\hat\wp^*\|_2^2 = \int\hat\wp^{*2}` on the
   grid), making it extensive and dimensionless, so that one ``w1`` suits every swarm size and
   target spread. The paper's (55) is recovered with
   :math:`w_1^{paper} = w_1 N / \|\hat\wp^*\|_2^2`.
4. **Ordered pairs.** (56) sums over :math:`i \ne \ell`, so every unordered pair counts
   twice; we keep that literally (the gradient carries the factor 2). Pairs come from one
   ``cKDTree.query_pairs(rho_robot, output_type="ndarray")`` per step; the stop rule's trial
   moves find their partners with one ``sparse_distance_matrix`` between a tree of the trial
   positions and the tree of the current ones (radius ``rho_robot``: at N = 10,000 a
   superset of radius ``rho_robot + step_length`` held ten times more pairs). Forces are
   accumulated with ``np.bincount``. Nothing is N x N.
5. **Per-robot target points** (SAPF/SPP baselines): a quadratic-then-conic well
   :math:`\psi(d) = d^2/(2R)` for :math:`d \le R`, :math:`d - R/2` beyond, with
   :math:`d = \|x_i - p_i\|` and ``R = target_capture_radius``. Its gradient has norm
   :math:`\min(d/R, 1)` (dimensionless, like the scaled PDF attraction), so far targets do not
   swamp the repulsion, and it is differentiable at the target.
6. **Stop rule: descent at the fixed step.** The speed rule fixes the step length
   :math:`\ell = v\Delta t`, so (57) can only choose directions, and a robot that always moves
   chatters around its equilibrium (with all robots moving at once, the paper's literal rule
   ran into a period-2 cycle in which U went up and down). We therefore make every step a
   descent step of U:

   a. robot ``i`` is a candidate if the full step along :math:`d_i = -\nabla_i U/\|\nabla_i U\|`
      lowers U with all other robots frozen (computed exactly: spline interpolation of
      ``G r`` plus the kernel self-term, the map distance at the new point, the robot pairs
      within :math:`\varphi + \ell`). For a locally quadratic potential this means the robot
      is more than half a step from its minimum along the line. A zero gradient (e.g. farther
      than the kernel's reach from a PDF target) means stop;
   b. the candidates move together only if the total U (recomputed at the projected new
      positions) decreases; otherwise the half with the largest single-move gains is tried,
      and so on (at most ``max_backtracks`` halvings, then nobody moves).

   A stopped robot restarts as soon as the target moves or a neighbour or obstacle pushes it
   (repulsion is part of U, and its gains are the largest, so pushed robots are kept first).
   ``ControlStep.potential_after < potential_before`` whenever a robot moves.
7. **Projection.** A step is checked along its segment (samples every half map cell): if it
   enters a cell occupied in the map given to :meth:`APFController.step`, or leaves the
   region, the robot slides: the x-only and y-only components of the step are tried, the
   longer one that stays free is kept, else the robot stays. Robots whose step was changed
   are counted in ``n_projected``. A robot that already stands in a cell the (updated) map
   calls occupied may move anywhere inside the region, so it can leave the obstacle.
10. **Far-field rule (beyond the paper).** Where the smoothed target density is below
    ``far_field_fraction`` (5 %) of its peak, (53) gives (almost) no pull, and on the paper
    scenario 47–53 % of the robots never arrived: stragglers in the tails of the initial PDF
    and robots pushed out of dense crowds stop for ever. Such a robot instead heads, at the
    robot speed and projected like every step, for the component of largest responsibility
    under the target mixture widened by ``far_field_bandwidth`` and re-weighted by each
    component's unfilled share (robots assigned to the nearest component), so surplus robots
    go where robots are missing. 0 disables it.
    10b. **Surplus rule (beyond the paper).** (53) is local: a component that holds more
    robots than its weight keeps them (the surplus settles just outside its 95 % ellipse),
    while a component the plan moved away from the crowd stays short. On the paper scenario
    the upper goal component was still 5-25 % short 300 steps after the plan had reached
    phi_f. When a component holds more than ``w_c + surplus_tolerance`` of the robots
    (nearest component by Mahalanobis distance), its outermost robots beyond that share
    follow the far-field direction of 10. 1 disables it.
    10c. **Far field along shortest paths.** Heading straight for the component pressed
    stragglers against walls for ever (seed 2 of the paper scenario: 12 % of the robots
    stuck on the blocked passage). Far-field robots follow the shortest path on a coarse grid
    (``far_field_grid``, 0.25 km; :class:`adoc_cvx.planning.GridPathPlanner`, soft
    clearance ``rho_obstacle``) to the chosen component's mean, and go straight where the
    segment toward it is free for the next 2 km. 0 keeps the straight rule.
    10d. **Filled means inside, once the target is final.** When the target is the goal
    itself (ADOC after the plan reached phi_f; PDF-APF always), a component counts as filled
    in the deficit of 10 only by the robots inside its 99 % ellipse. Counting every robot at
    its nearest component let a crowd stuck between two goal components make the one it was
    meant for look full, so the far field sent it elsewhere and it stalled (emd, seed 0: 118
    robots stuck, T = 850). In transit the planned components move and the robots lag, so
    there every robot counts (inside-only counting there made T worse: 756 -> 1068).
11. **Clearance of one map cell.** Steps are projected against m_k dilated by
    ``clearance_cells`` (1) cells. The learned map's edges are accurate to about a cell (the
    Hilbert map's RBF features blur them): on the paper scenario all 2740 robot-steps that
    PDF-APF spent inside TRUE obstacles were in cells adjacent to the map's obstacles.
13. **gamma = 1 by default (the paper: 0.85).** U_att = ||phi* - gamma phi~||^2 is minimised
    over densities phi~ by (phi* - lambda)_+ / gamma with lambda > 0 when gamma < 1: the
    swarm over-fills the densest components by up to 1/gamma and starves the others. On the
    paper scenario (N = 500) gamma = 0.85 ended with goal shares [0.33, 0.43, 0.05] against
    [0.3, 0.4, 0.3] (82 % arrived, no success); gamma = 1 gave [0.30, 0.40, 0.25] and success
    (emd, T = 1087).
12. **Per-robot targets (SAPF, SPP) keep the paper's constant speed.** The descent stop rule
    of decision 6 deadlocked queues of robots sharing a path (each full step would bring a
    robot within ``rho_robot`` of the one ahead, so nobody moved again). With target points
    every robot farther than half a step from its target, or within ``rho_robot`` of
    another robot, moves at v along -grad U, as the paper states for all methods; the
    descent rule stays for PDF targets, where no robot has a target of its own.
14. **Robot bodies and the safety layer** (:mod:`adoc_cvx.control.safety`, beyond the
    paper): every proposed step is shortened, never redirected, until no two bodies of
    radius ``robots.radius`` overlap at any time of the step and no step touches a cell of
    m_k; see ``docs/decisions.md``, "robot bodies and a safety layer".
"""

from .controller import APFController
from .density import DensityGrid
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
from .projection import project_steps
from .safety import SafeStep, SafetyParams, conflicting_pairs, enforce_safety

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
    "SafetyParams",
    "SafeStep",
    "enforce_safety",
    "conflicting_pairs",
]
