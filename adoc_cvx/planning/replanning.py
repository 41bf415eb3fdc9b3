r"""When and on which map :class:`~adoc_cvx.planning.ADOCPlanner` replans (a mixin).

A replan happens at the first step, when the segment is used up (:math:`l = T_k`), and --
with ``replan_on_map_change`` -- as soon as a map change raises the obstacle cost of the rest
of the segment (``"map_change"``, :func:`~adoc_cvx.planning.segments.remaining_cost_raised`)
or frees cells and lowers the segment's predicted cost to go by more than ``replan_gain`` of
it (``"map_cheaper"``, :func:`~adoc_cvx.planning.segments.cost_to_go_drop`).

The segment is planned and followed on :math:`m_k` without its doubted cells (obstacles that
sensing contradicted, :meth:`adoc_cvx.mapping.MapUpdate.doubted`: the free-space assumption
for what is no longer known), or -- when a goal is cut off there -- on the exploration costs,
or on the probe (:mod:`adoc_cvx.planning.exploration`); ``"unreachable"`` is raised only
when the sensed obstacles enclose a goal component at cell level.

Decisions (docs/decisions.md, "planning"):

* replan when a map change raises the cost
* replan when a map change lowers the cost to go
* prior obstacles are beliefs; explore before "unreachable"
* "unreachable" is decided on the cells of the sensed obstacles
"""

from __future__ import annotations

import numpy as np

from adoc_cvx.exceptions import UnreachableGoalError
from adoc_cvx.mapping import MapUpdate
from adoc_cvx.ot import GMM
from adoc_cvx.planning.exploration import enclosed_error, enclosed_goals, sensed_map
from adoc_cvx.planning.segments import cost_to_go_drop, remaining_cost_raised
from adoc_cvx.world import OccupancyGrid

__all__: list[str] = []


class _Replanning:
    """The replan triggers and the choice of map of :class:`ADOCPlanner` (which sets the
    attributes used here in its ``__init__`` and ``reset``)."""

    def _plan_map(self, obstacle_map: OccupancyGrid, map_update: MapUpdate | None) -> OccupancyGrid:
        """The map the segment is followed on: the sensed obstacles if probing, :math:`m_k`
        without the belief-only cells if exploring, else without the doubted ones (module
        notes of :mod:`adoc_cvx.planning.exploration`)."""
        if self._probing and map_update is not None and map_update.sensed_occupied is not None:
            return map_update.sensed_occupied
        cells = None if map_update is None else map_update.doubted
        if self._exploring and map_update is not None:
            cells = map_update.belief_only
        if cells is None or not cells.occupied.any():
            return obstacle_map
        cached = self._sensed
        if cached is None or cached[0] is not obstacle_map or cached[1] is not cells:
            cached = (obstacle_map, cells, sensed_map(obstacle_map, cells))
            self._sensed = cached
        return cached[2]

    def _use_belief(self, cells: OccupancyGrid | None, confidence: float) -> None:
        """Put ``confidence`` times the masses on ``cells`` into the roadmap's costs (None or
        no cell: none), unless the same term is there already."""
        cells = None if cells is None or not cells.occupied.any() else cells
        now = self._belief_term
        if cells is None and now is None and not self.roadmap.exploring:
            return
        if cells is not None and now is not None and now[1] == confidence:
            if np.array_equal(now[0].occupied, cells.occupied):
                return
        self.roadmap.set_belief(cells, confidence)
        self._belief_term = None if cells is None else (cells, confidence)

    def _replan_reason(
        self, obstacle_map: OccupancyGrid, update: MapUpdate | None = None
    ) -> str | None:
        if self._initial is None:
            raise RuntimeError("call reset(initial, obstacle_map) first")
        if not isinstance(obstacle_map, OccupancyGrid):
            raise TypeError(
                f"obstacle_map must be an OccupancyGrid, got {type(obstacle_map).__name__}"
            )
        if self.finished:
            return None
        if self._segment is None:
            return "restart" if getattr(self, "_restarted", False) else "initial"
        if self._offset >= self._segment.n_steps:
            return "scheduled"
        if self.replan_on_map_change and self._segment_cost_raised(obstacle_map):
            return "map_change"
        if self.replan_on_map_change and self._segment_cost_lowered(obstacle_map, update):
            return "map_cheaper"
        return None

    def _segment_cost_lowered(self, obstacle_map: OccupancyGrid, update: MapUpdate | None) -> bool:
        """Does ``obstacle_map`` free cells and lower the segment's predicted cost to go by
        more than ``replan_gain`` of it (:func:`~adoc_cvx.planning.segments.cost_to_go_drop`)?"""
        seg, cached = self._segment, self._lowered
        if cached is not None and cached[0] is obstacle_map:
            return cached[1]
        lowered = False
        old = seg.obstacle_map
        if (
            self._goal_pairs is not None
            and obstacle_map is not old
            and old.same_geometry(obstacle_map)
            and np.any(old.occupied & ~obstacle_map.occupied)
        ):
            drop, predicted = cost_to_go_drop(self.roadmap, self._goal_pairs, obstacle_map)
            lowered = drop > self.params.replan_gain * predicted
        self._lowered = (obstacle_map, lowered)
        return lowered

    def _segment_cost_raised(self, obstacle_map: OccupancyGrid) -> bool:
        """Does ``obstacle_map`` raise the obstacle cost of the rest of the segment?"""
        seg = self._segment
        if obstacle_map is seg.obstacle_map:
            return False
        if self._check is not None and self._check[0] is obstacle_map:
            return self._check[2]
        if not seg.obstacle_map.same_geometry(obstacle_map):
            raised = True  # another grid: the old masses say nothing
        else:
            raised = remaining_cost_raised(
                seg, self._offset, obstacle_map, self.roadmap, self.replan_tolerance
            )
        self._check = (obstacle_map, self.step, raised)
        return raised

    def _replan(
        self, start: GMM, obstacle_map: OccupancyGrid, reason: str, update: MapUpdate | None
    ) -> None:
        """Plan on :math:`m_k` without the doubted cells; if a goal is cut off there
        and ``update`` names belief-only cells, plan on the exploration costs; if the roadmap
        still cuts it off, raise only if the sensed obstacles enclose it at cell level, else
        probe (module notes of :mod:`adoc_cvx.planning.exploration`)."""
        belief = None if update is None else update.belief_only
        confidence = 1.0 if update is None else update.prior_confidence
        self.roadmap.set_hard_walls(True)
        self._exploring = self._probing = False
        self._use_belief(None, confidence)
        try:
            self._plan(start, self._plan_map(obstacle_map, update), reason, exploring=False)
            return
        except UnreachableGoalError as exc:
            error = exc
        explored = belief is not None and bool(belief.occupied.any())
        sensed = obstacle_map if belief is None else sensed_map(obstacle_map, belief)
        if explored:
            self._use_belief(belief, confidence)
            try:
                self._plan(start, sensed, reason, exploring=True)
                self._exploring = True
                return
            except UnreachableGoalError as exc:
                error = exc
        known = None if update is None else update.sensed_occupied
        enclosed = enclosed_goals(sensed if known is None else known, start, self.goal)
        if enclosed:
            self._use_belief(None, confidence)
            raise enclosed_error(error, self.goal, explored, enclosed) from error
        # the cells connect what the roadmap cuts off: probe the gap with soft walls, planned
        # and followed on the sensed obstacles, through which the cells connect
        self.roadmap.set_hard_walls(False)
        try:
            self._plan(start, sensed if known is None else known, reason, exploring=True)
        except UnreachableGoalError:
            self.roadmap.set_hard_walls(True)
            self._use_belief(None, confidence)
            raise error from None
        self._exploring = self._probing = True
