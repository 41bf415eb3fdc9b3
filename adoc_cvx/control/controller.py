r"""The APF controller of Section VI-A: one control step (57) for the whole swarm.

:meth:`APFController.step` composes three concepts, each in its own method:

1. **the paper's law**, descent on the potential ``U`` of (55) at the speed ``v``
   (:mod:`adoc_cvx.control.potentials`): with a PDF target under the stop rule of decision 6
   (:meth:`APFController._descent_moves`), with per-robot target points at constant speed
   (decision 12, :meth:`APFController._constant_speed_moves`);
2. **the rules beyond the paper** (decisions 10-10d, :mod:`adoc_cvx.control.rules`): far-field
   and surplus robots head for the unfilled components instead
   (:meth:`APFController._far_field_moves`);
3. **the projection** of every step onto the free part of the map dilated by
   ``clearance_cells`` (decisions 7, 11; :func:`~adoc_cvx.control.project_steps`).

Decisions are numbered as in :mod:`adoc_cvx.control`.

Decisions (docs/decisions.md, "control"):

2. prediction at u = 0
3. attraction scaled by N over the target norm
6. stop rule is descent at the fixed speed
7. projection against the known map
10. far-field rule for stragglers
10d. final target is filled from inside
11. one map cell of clearance
12. per-robot targets keep constant speed
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from adoc_cvx.control.density import DensityGrid
from adoc_cvx.control.params import APFParams, ControlStep, _as_positions
from adoc_cvx.control.potentials import (
    _attraction_field,
    _kernel_self_term,
    _obstacle_terms,
    _Pairs,
    _robot_gradient_from_pairs,
    _robot_pairs,
    _robot_terms,
    target_points_gradient,
    target_points_potential,
)
from adoc_cvx.control.projection import clearance_map, project_steps
from adoc_cvx.control.rules import (
    _component_shares,
    _deficit_target,
    _FarFieldRouter,
    _surplus_robots,
)
from adoc_cvx.ot import GMM
from adoc_cvx.world import OccupancyGrid

__all__ = ["APFController"]


class _PotentialState(NamedTuple):
    """U and its gradient at the current positions, with what the stop rule reuses."""

    gradient: np.ndarray  # dU/dy_i, (N, 2)
    # (idx, trial) -> change of the attraction term when robot idx[m] alone moves to trial[m]
    attraction_change: Callable[[np.ndarray, np.ndarray], np.ndarray]
    obstacle_value: np.ndarray  # U_obs^i, (N,)
    pairs: _Pairs  # robot pairs within rho_robot
    tree: cKDTree | None  # of the positions (None for a single robot)
    value: float  # U


class _Moves(NamedTuple):
    """Which robots move this step and where to (before the velocities are derived)."""

    move: np.ndarray  # bool, (N,)
    proposal: np.ndarray  # projected new positions, (N, 2), valid where ``move``
    projected: np.ndarray  # bool, (N,): the projection changed the step
    potential_after: float
    n_backtracks: int


def _descent_directions(gradient: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robots with a finite, non-zero gradient and their unit directions -grad U / |grad U|
    (zero rows for the others)."""
    norm = np.linalg.norm(gradient, axis=1)
    candidate = np.flatnonzero(np.isfinite(norm) & (norm > 0))
    direction = np.zeros((gradient.shape[0], 2))
    direction[candidate] = -gradient[candidate] / norm[candidate, None]
    return candidate, direction


def _control_step(
    p: np.ndarray, direction: np.ndarray, moves: _Moves, potential_before: float, params: APFParams
) -> ControlStep:
    """The speed rule (|u| = v along ``direction``), or the projected displacement over dt
    where the projection changed the step."""
    move, proposal = moves.move, moves.proposal
    projected = moves.projected & move
    velocities = np.zeros((p.shape[0], 2))
    velocities[move] = params.speed * direction[move]
    velocities[projected] = (proposal[projected] - p[projected]) / params.dt
    velocities = velocities + 0.0  # no negative zeros
    new_positions = p.copy()
    new_positions[move] = proposal[move]
    moving = move & np.any(velocities != 0, axis=1)
    return ControlStep(
        velocities=velocities,
        moving=moving,
        new_positions=new_positions,
        n_projected=int(projected.sum()),
        projected=projected,
        potential_before=potential_before,
        potential_after=moves.potential_after,
        n_backtracks=moves.n_backtracks,
    )


class APFController:
    """The APF controller of Section VI-A.

    Parameters
    ----------
    params : APFParams, optional
        Defaults to ``APFParams()``.
    region_grid : OccupancyGrid, optional
        Any grid over the region; its extent fixes the density grid. Without it the extent of
        the first ``obstacle_map`` given to :meth:`step` is used. Obstacle maps passed later
        must cover the same extent.

    Examples
    --------
    >>> import numpy as np
    >>> from adoc_cvx.world import OccupancyGrid
    >>> grid = OccupancyGrid(np.zeros((40, 40), bool), 0.05)
    >>> ctrl = APFController(APFParams())
    >>> out = ctrl.step(np.array([[0.5, 0.5]]), grid, target_points=np.array([[1.5, 0.5]]))
    >>> out.velocities.round(6).tolist()
    [[5.0, 0.0]]
    """

    def __init__(
        self, params: APFParams | None = None, *, region_grid: OccupancyGrid | None = None
    ) -> None:
        self.params = APFParams() if params is None else params
        if not isinstance(self.params, APFParams):
            raise TypeError(f"params must be an APFParams, got {type(self.params).__name__}")
        self._extent = None if region_grid is None else tuple(region_grid.extent)
        self._grid: DensityGrid | None = None
        self._target_cache: tuple[GMM, np.ndarray, np.ndarray] | None = None
        self._clearance_cache: tuple[OccupancyGrid, OccupancyGrid] | None = None
        self._far_field = _FarFieldRouter(self.params)

    # -- helpers --------------------------------------------------------------------------
    def density_grid(self, obstacle_map: OccupancyGrid) -> DensityGrid:
        """The density grid for the region (built once)."""
        extent = tuple(obstacle_map.extent)
        if self._extent is None:
            self._extent = extent
        if not np.allclose(extent, self._extent, rtol=0, atol=1e-9):
            raise ValueError(
                f"obstacle_map covers {extent}, but the controller's region is {self._extent}"
            )
        if self._grid is None:
            self._grid = DensityGrid.covering(self._extent, self.params.density_resolution)
        return self._grid

    def _target_fields(self, target: GMM, grid: DensityGrid) -> tuple[np.ndarray, np.ndarray]:
        cache = self._target_cache
        if cache is not None and cache[0] is target:
            return cache[1], cache[2]
        a = grid.sample_gmm(target)
        if not np.any(a > 0):
            raise ValueError("target_pdf has no mass inside the region")
        smoothed = grid.smooth(a, self.params.kde_bandwidth)
        self._target_cache = (target, a, smoothed)
        return a, smoothed

    def clearance_map(self, obstacle_map: OccupancyGrid) -> OccupancyGrid:
        """The map the steps are projected against: m_k dilated by ``clearance_cells``
        (decision 11), cached while the same map object is passed."""
        cache = self._clearance_cache
        if cache is not None and cache[0] is obstacle_map:
            return cache[1]
        inflated = clearance_map(obstacle_map, int(self.params.clearance_cells), previous=cache)
        self._clearance_cache = (obstacle_map, inflated)
        return inflated

    def _far_robots(self, p, obstacle_map, target_pdf, shares=None) -> np.ndarray:
        """Indices of robots where the smoothed target density is below
        ``far_field_fraction`` of its peak (decision 10), together with the surplus robots
        of over-filled components (decision 10b); empty for point targets."""
        prm = self.params
        if target_pdf is None:
            return np.zeros(0, dtype=np.intp)
        far = np.zeros(0, dtype=np.intp)
        if prm.far_field_fraction > 0:
            grid = self.density_grid(obstacle_map)
            _, smoothed = self._target_fields(target_pdf, grid)
            density = grid.interpolate(smoothed, p)
            far = np.flatnonzero(density < prm.far_field_fraction * float(smoothed.max()))
        if prm.surplus_tolerance < 1 and target_pdf.n_components > 1:
            surplus = _surplus_robots(p, target_pdf, tolerance=prm.surplus_tolerance, shares=shares)
            far = np.union1d(far, surplus)
        return far

    def _check_inputs(self, positions, obstacle_map, target_pdf, target_points):
        p = _as_positions(positions)
        if not isinstance(obstacle_map, OccupancyGrid):
            raise TypeError(
                f"obstacle_map must be an OccupancyGrid, got {type(obstacle_map).__name__}"
            )
        if (target_pdf is None) == (target_points is None):
            raise ValueError(
                "give exactly one of target_pdf (a GMM) or target_points (an (N, 2) array); "
                f"got target_pdf={'set' if target_pdf is not None else None}, "
                f"target_points={'set' if target_points is not None else None}"
            )
        points = None
        if target_points is not None:
            points = _as_positions(target_points, "target_points")
            if points.shape != p.shape:
                raise ValueError(
                    f"target_points has shape {points.shape}; expected {p.shape} (one per robot)"
                )
        elif not isinstance(target_pdf, GMM):
            raise TypeError(f"target_pdf must be a GMM, got {type(target_pdf).__name__}")
        _, _, inside = obstacle_map.cell_index(p)
        if not inside.all():
            bad = int(np.flatnonzero(~inside)[0])
            raise ValueError(
                f"positions[{bad}] = {p[bad].tolist()} lies outside the region "
                f"{obstacle_map.extent}"
            )
        return p, points

    def _attraction(self, p, obstacle_map, target_pdf, points):
        """(gradient (N, 2), per-robot potential change function for trial moves)."""
        prm = self.params
        n = p.shape[0]
        if points is not None:
            r = prm.target_capture_radius
            grad = prm.w1 * target_points_gradient(p, points, capture_radius=r)

            def delta(idx, trial):
                now = target_points_potential(p[idx], points[idx], capture_radius=r)
                new = target_points_potential(trial, points[idx], capture_radius=r)
                return prm.w1 * (new - now)

            value = prm.w1 * float(target_points_potential(p, points, capture_radius=r).sum())
            return grad, delta, value
        grid = self.density_grid(obstacle_map)
        a, smoothed_target = self._target_fields(target_pdf, grid)
        h = prm.kde_bandwidth
        field = _attraction_field(p, a, smoothed_target, grid, prm.gamma, h)
        scale = prm.w1 * n / field.target_norm2  # decision 3
        s = field.smoothed_residual
        grad = scale * (-(2.0 * prm.gamma / n)) * grid.interpolate_gradient(s, p)
        self_term = prm.gamma**2 / n**2 * _kernel_self_term(prm.step_length, h)

        def delta(idx, trial):
            change = grid.interpolate(s, trial) - grid.interpolate(s, p[idx])
            return scale * (-(2.0 * prm.gamma / n) * change + self_term)

        return grad, delta, scale * field.value

    def _potential_value(self, p, obstacle_map, target_pdf, points) -> float:
        prm = self.params
        if points is not None:
            att = prm.w1 * float(
                target_points_potential(p, points, capture_radius=prm.target_capture_radius).sum()
            )
        else:
            grid = self.density_grid(obstacle_map)
            a, smoothed_target = self._target_fields(target_pdf, grid)
            field = _attraction_field(p, a, smoothed_target, grid, prm.gamma, prm.kde_bandwidth)
            att = prm.w1 * p.shape[0] / field.target_norm2 * field.value  # decision 3
        obs, _ = _obstacle_terms(
            obstacle_map.distance_to_obstacle(p), prm.rho_obstacle, prm.rho_floor
        )
        rob, _ = _robot_terms(_robot_pairs(p, prm.rho_robot).dist, prm.rho_robot, prm.rho_floor)
        return att + prm.w2 * (float(obs.sum()) + 2.0 * float(rob.sum()))

    def potential(
        self,
        positions: ArrayLike,
        obstacle_map: OccupancyGrid,
        *,
        target_pdf: GMM | None = None,
        target_points: ArrayLike | None = None,
    ) -> float:
        """The potential ``U`` that :meth:`step` descends (module notes, decision 3).

        Parameters are as for :meth:`step`.

        Returns
        -------
        float
        """
        p, points = self._check_inputs(positions, obstacle_map, target_pdf, target_points)
        return self._potential_value(p, obstacle_map, target_pdf, points)

    def gradient(
        self,
        positions: ArrayLike,
        obstacle_map: OccupancyGrid,
        *,
        target_pdf: GMM | None = None,
        target_points: ArrayLike | None = None,
    ) -> np.ndarray:
        """Gradient of :meth:`potential` with respect to each robot position.

        Returns
        -------
        ndarray, shape (N, 2)
        """
        p, points = self._check_inputs(positions, obstacle_map, target_pdf, target_points)
        return self._gradient(p, obstacle_map, target_pdf, points)[0]

    def _gradient(self, p, obstacle_map, target_pdf, points) -> _PotentialState:
        prm = self.params
        n = p.shape[0]
        grad, att_delta, att_value = self._attraction(p, obstacle_map, target_pdf, points)
        dist, dgrad = obstacle_map.distance_and_gradient(p)
        obs_value, obs_slope = _obstacle_terms(dist, prm.rho_obstacle, prm.rho_floor)
        tree = cKDTree(p) if n > 1 else None
        pairs = _robot_pairs(p, prm.rho_robot, tree)
        grad = grad + prm.w2 * (
            obs_slope[:, None] * dgrad
            + _robot_gradient_from_pairs(pairs, n, prm.rho_robot, prm.rho_floor)
        )
        rob_value, _ = _robot_terms(pairs.dist, prm.rho_robot, prm.rho_floor)
        u_now = att_value + prm.w2 * (float(obs_value.sum()) + 2.0 * float(rob_value.sum()))
        return _PotentialState(grad, att_delta, obs_value, pairs, tree, u_now)

    def _single_move_change(self, p, idx, trial, obstacle_map, att_delta, obs_value, pairs, tree):
        """Change of U when robot idx[m] alone moves to trial[m] (others frozen), (len(idx),)."""
        prm = self.params
        n = p.shape[0]
        change = att_delta(idx, trial)
        # obstacle term at the predicted position (decision 2)
        trial_obs, _ = _obstacle_terms(
            obstacle_map.distance_to_obstacle(trial), prm.rho_obstacle, prm.rho_floor
        )
        change = change + prm.w2 * (trial_obs - obs_value[idx])
        # robot term 2 * sum_l U_rob(|y_i - y_l|), now and at the predicted position
        now_rob, _ = _robot_terms(pairs.dist, prm.rho_robot, prm.rho_floor)
        per_robot_now = np.bincount(pairs.i, now_rob, minlength=n) + np.bincount(
            pairs.j, now_rob, minlength=n
        )
        # partners within rho_robot of each trial position, the others frozen: one tree query
        per_trial = np.zeros(idx.size)
        if tree is not None and idx.size:
            found = cKDTree(trial).sparse_distance_matrix(
                tree, prm.rho_robot, output_type="ndarray"
            )
            keep = found["j"] != idx[found["i"]]  # not the robot itself
            u_trial, _ = _robot_terms(found["v"][keep], prm.rho_robot, prm.rho_floor)
            per_trial = np.bincount(found["i"][keep], u_trial, minlength=idx.size)
        return change + prm.w2 * 2.0 * (per_trial - per_robot_now[idx])

    def step(
        self,
        positions: ArrayLike,
        obstacle_map: OccupancyGrid,
        *,
        target_pdf: GMM | None = None,
        target_points: ArrayLike | None = None,
        final_target: bool = False,
        scouts: ArrayLike | None = None,
    ) -> ControlStep:
        """One control step (57) with the speed rule, the stop rule and the projection.

        Parameters
        ----------
        positions : array_like, shape (N, 2)
            Current robot positions (km), inside the region.
        obstacle_map : OccupancyGrid
            The current map :math:`m_k` (occupied cells repel and are never entered).
        target_pdf : GMM, optional
            Target density :math:`\\hat\\wp^*_{k+1}` (ADOC, PDF-APF).
        target_points : array_like, shape (N, 2), optional
            One target point per robot (SAPF, SPP). Exactly one of the two must be given.
        final_target : bool, keyword-only
            ``target_pdf`` is the final goal (decision 10d): the far-field rule counts a
            component as filled only by the robots inside its 99 % ellipse.
        scouts : array_like of bool, keyword-only, optional
            Accepted for the common interface and not used: in the paper's APF a scout
            component draws robots through the density like any other.

        Returns
        -------
        ControlStep
        """
        p, points = self._check_inputs(positions, obstacle_map, target_pdf, target_points)
        n = p.shape[0]
        if n == 0:
            empty = np.zeros((0, 2))
            return ControlStep(empty, np.zeros(0, bool), empty, 0, np.zeros(0, bool), 0.0, 0.0, 0)
        state = self._gradient(p, obstacle_map, target_pdf, points)
        candidate, direction = _descent_directions(state.gradient)
        blocking_map = self.clearance_map(obstacle_map)
        if points is not None:
            moves = self._constant_speed_moves(
                p, obstacle_map, points, state, candidate, direction, blocking_map
            )
            return _control_step(p, direction, moves, state.value, self.params)
        # nearest components and shares, computed once for the surplus rule and the deficit
        shares = _component_shares(p, target_pdf)
        far = self._far_robots(p, obstacle_map, target_pdf, shares)
        moves = self._descent_moves(
            p, obstacle_map, target_pdf, state, candidate, direction, far, blocking_map
        )
        if far.size:  # decision 10: stragglers head for the target, whatever U does
            deficit = _deficit_target(p, target_pdf, inside_only=final_target, shares=shares)
            direction[far] = self._far_field.directions(p[far], deficit, obstacle_map)
            self._far_field_moves(p, far, direction, moves, blocking_map)
        return _control_step(p, direction, moves, state.value, self.params)

    def _descent_moves(
        self, p, obstacle_map, target_pdf, state, candidate, direction, far, blocking_map
    ) -> _Moves:
        """The paper's law (57) for a PDF target under the stop rule (decision 6): the
        robots whose full step lowers U with the others frozen (6a), except the far-field
        ones, move together if that lowers U, else the better half of them, and so on (6b)."""
        prm = self.params
        n = p.shape[0]
        ell = prm.step_length
        gain = np.zeros(n)
        if candidate.size:
            trial = p[candidate] + ell * direction[candidate]
            gain[candidate] = -self._single_move_change(
                p,
                candidate,
                trial,
                obstacle_map,
                state.attraction_change,
                state.obstacle_value,
                state.pairs,
                state.tree,
            )
        gain[far] = 0.0  # they follow decision 10 instead
        movers = np.flatnonzero(gain > 0)
        movers = movers[np.argsort(-gain[movers], kind="stable")]  # largest gain first
        steps = np.zeros((n, 2))
        steps[movers] = ell * direction[movers]
        proposal, projected = project_steps(p, steps, blocking_map)
        chosen, u_after, n_backtracks = self._backtrack(
            p, obstacle_map, target_pdf, movers, proposal, state.value
        )
        move = np.zeros(n, dtype=bool)
        move[chosen] = True
        return _Moves(move, proposal, projected, u_after, n_backtracks)

    def _backtrack(
        self, p, obstacle_map, target_pdf, movers, proposal, u_now
    ) -> tuple[np.ndarray, float, int]:
        """Decision 6b: the largest-gain prefix of ``movers`` (halved up to
        ``max_backtracks`` times) whose joint move lowers U; (chosen, U after, halvings)."""
        chosen = movers
        for attempt in range(self.params.max_backtracks + 1):
            if chosen.size == 0:
                return chosen, u_now, attempt
            new_positions = p.copy()
            new_positions[chosen] = proposal[chosen]
            u_try = self._potential_value(new_positions, obstacle_map, target_pdf, None)
            if u_try < u_now:
                return chosen, u_try, attempt
            chosen = chosen[: chosen.size // 2]
        return chosen[:0], u_now, self.params.max_backtracks + 1  # every halving failed

    def _constant_speed_moves(
        self, p, obstacle_map, points, state, candidate, direction, blocking_map
    ) -> _Moves:
        """Decision 12: with per-robot target points every robot farther than half a step
        from its target, or within ``rho_robot`` of another robot, moves at v along -grad U
        (the paper's law, no stop rule)."""
        n = p.shape[0]
        ell = self.params.step_length
        away = np.linalg.norm(points - p, axis=1) > 0.5 * ell
        pushed = np.zeros(n, dtype=bool)
        if state.pairs.i.size:
            pushed[state.pairs.i] = True
            pushed[state.pairs.j] = True
        chosen = candidate[away[candidate] | pushed[candidate]]
        steps = np.zeros((n, 2))
        steps[chosen] = ell * direction[chosen]
        proposal, projected = project_steps(p, steps, blocking_map)
        trial_positions = p.copy()
        trial_positions[chosen] = proposal[chosen]
        u_after = self._potential_value(trial_positions, obstacle_map, None, points)
        move = np.zeros(n, dtype=bool)
        move[chosen] = True
        return _Moves(move, proposal, projected, u_after, 0)

    def _far_field_moves(self, p, far, direction, moves, blocking_map) -> None:
        """Decision 10: the far-field robots step along their ``direction`` rows, projected
        like every step, whatever U does (updates ``moves``' arrays in place)."""
        far_steps = np.zeros((p.shape[0], 2))
        far_steps[far] = self.params.step_length * direction[far]
        far_prop, far_proj = project_steps(p, far_steps, blocking_map)
        moves.proposal[far] = far_prop[far]
        moves.projected[far] = far_proj[far]
        moves.move[far] = np.any(direction[far] != 0, axis=1)
