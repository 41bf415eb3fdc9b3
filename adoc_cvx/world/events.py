"""A world that changes: obstacle events and the truth map they produce step by step.

An :class:`ObstacleEvent` adds and/or removes shapes of the true obstacle set at one step
``k`` (1-based, the step before whose sensing it applies). :class:`ChangingWorld` holds the
current shapes and the rasterized truth, and applies the events of a step
(:meth:`ChangingWorld.advance`), returning the cells whose occupancy changed.

Decisions (docs/decisions.md, "sim and metrics"):

* obstacle events change the truth before the sensing of their step
* robots an added shape covers are trapped
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from adoc_cvx.world.shapes import Region, Shape, rasterize

__all__ = ["ObstacleEvent", "ChangingWorld", "event_problems"]


@dataclass(frozen=True)
class ObstacleEvent:
    """Shapes added to and removed from the true obstacles at step ``step``.

    Parameters
    ----------
    step : int
        The step k (1 <= k <= ``time.max_steps``) at whose start, before sensing, the event
        applies.
    add : tuple of Shape
        Shapes that appear.
    remove : tuple of Shape
        Shapes that vanish; each must equal a shape present at that step (in the truth
        initially or added by an earlier event).
    """

    step: int
    add: tuple[Shape, ...] = ()
    remove: tuple[Shape, ...] = ()


def event_problems(
    truth: Sequence[Shape],
    events: Sequence[ObstacleEvent],
    max_steps: int,
    *,
    check_presence: bool = True,
) -> list[tuple[str, object, str]]:
    """Every violated event rule as ``(key path below obstacles.events, value, rule)``.

    Rules: ``step`` within ``[1, max_steps]``; an event adds or removes something; a removed
    shape is present at that step (events apply in step order, a step's events in list
    order, each event's removals before its additions; skipped with
    ``check_presence=False``, e.g. when some shapes could not be parsed).
    """
    out: list[tuple[str, object, str]] = []
    for i, ev in enumerate(events):
        if not 1 <= ev.step <= max_steps:
            out.append(
                (f"[{i}].step", ev.step, f"must be within [1, time.max_steps = {max_steps}]")
            )
        if not ev.add and not ev.remove:
            out.append((f"[{i}]", {"step": ev.step}, "must add or remove at least one shape"))
    if not check_presence:
        return out
    present = list(truth)
    for i in sorted(range(len(events)), key=lambda j: (events[j].step, j)):
        ev = events[i]
        for j, shape in enumerate(ev.remove):
            if shape in present:
                present.remove(shape)
            else:
                out.append(
                    (
                        f"[{i}].remove[{j}]",
                        shape,
                        f"is not present at step {ev.step}; a removed shape must equal one in "
                        "obstacles.truth or added by an earlier event",
                    )
                )
        present.extend(ev.add)
    return out


class ChangingWorld:
    """The true obstacles and their grid, changed by events as the steps go.

    Parameters
    ----------
    truth : sequence of Shape
        The shapes at step 0.
    events : sequence of ObstacleEvent
        Checked beforehand (:func:`event_problems`).
    region : Region
    resolution : float
        Cell side of the truth grid (km).
    """

    def __init__(
        self,
        truth: Sequence[Shape],
        events: Sequence[ObstacleEvent],
        region: Region,
        resolution: float,
    ) -> None:
        self.region = region
        self.resolution = float(resolution)
        self.shapes: list[Shape] = list(truth)
        self._events = sorted(events, key=lambda ev: ev.step)  # stable: list order per step
        self.grid = rasterize(self.shapes, region, self.resolution)
        self.n_events_applied = 0

    @property
    def event_steps(self) -> tuple[int, ...]:
        return tuple(ev.step for ev in self._events)

    def advance(self, step: int) -> np.ndarray | None:
        """Apply the events of ``step``; the cells whose occupancy changed, shape (ny, nx),
        or None if no event applies (or the events changed no cell)."""
        due = [ev for ev in self._events if ev.step == step]
        if not due:
            return None
        for ev in due:
            for shape in ev.remove:
                self.shapes.remove(shape)
            self.shapes.extend(ev.add)
            self.n_events_applied += 1
        grid = rasterize(self.shapes, self.region, self.resolution)
        changed = grid.occupied != self.grid.occupied
        self.grid = grid
        return changed if changed.any() else None

    def covered(self, positions: np.ndarray) -> np.ndarray:
        """Whether each position lies in an occupied cell of the current truth, shape (n,)
        (positions outside the region count as not covered)."""
        rows, cols, inside = self.grid.cell_index(positions)
        return inside & self.grid.occupied[rows, cols]
