r"""Online obstacle maps: what a mapper is, the sensing bookkeeping they share, and
:func:`make_mapper`.

Symbols
-------
=====================================  ==============================================
paper                                  code
=====================================  ==============================================
:math:`h(\mathbf{x}, t)` (before 1)      :meth:`Mapper.occupancy_probability`
:math:`m(\mathbf{x}, t)` (1)             :meth:`Mapper.obstacle_map` (``h > 0.5``)
:math:`\mathcal{S}(t)` (Section II)      :func:`adoc_cvx.world.sensed_mask`
:math:`\hat{\mathcal{B}}_0`              ``prior`` (an :class:`~adoc_cvx.world.OccupancyGrid`)
=====================================  ==============================================

Mappers
-------
A mapper owns the obstacle map the robots know. :func:`make_mapper` builds one by name:
``"hilbert"`` (default; :class:`~adoc_cvx.mapping.hilbert.HilbertMapper`, Ramos & Ott 2016,
the paper's ref. [26]) or ``"grid"`` (:class:`~adoc_cvx.mapping.grid_mapper.GridMapper`, a
Bayesian log-odds grid); their options and defaults are :data:`MAPPER_OPTIONS`.

``update(positions)`` returns a frozen :class:`MapUpdate` whose ``bbox`` covers every cell of
:math:`m` that changed during that call (changes of h that leave m unchanged are not
reported).

Sensed and believed cells
-------------------------
A mapper records which cells were ever sensed (:meth:`_BaseMapper.sensed_mask`); an
occupied cell of m that is occupied in the prior and was never sensed is an obstacle known
only by belief (:meth:`_BaseMapper.belief_only_mask`). Its confidence is the mapper's
``prior_confidence`` (it scales the prior's logit). The planner may explore through such
cells when the goal is cut off.

Decisions (docs/decisions.md, "mapping"):

* prior as a logit offset
* local Newton, not SGD
* labels are the true occupancy
* MapUpdate reports changes of m

Decisions (docs/decisions.md, "planning"):

* replan when a map change lowers the cost to go
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage

from adoc_cvx.world import OccupancyGrid, sensed_mask

if TYPE_CHECKING:
    pass

__all__ = ["MapUpdate", "Mapper"]


@dataclass(frozen=True)
class MapUpdate:
    """What one :meth:`Mapper.update` changed in the obstacle map m.

    Attributes
    ----------
    changed : bool
        Whether any cell of m changed.
    bbox : tuple (x0, y0, x1, y1) of float, or None
        Km box covering every changed cell (cell edges); None when nothing changed.
    n_changed_cells : int
    belief_only : OccupancyGrid or None
        The cells of m occupied only by prior belief after this update
        (:meth:`_BaseMapper.belief_only_mask`); None when the mapper does not tell.
    prior_confidence : float
        The mapper's confidence in its prior, in (0, 1].
    sensed_occupied : OccupancyGrid or None
        The cells of m occupied and sensed at least once (the obstacles known from a sensor,
        not inferred or believed); None when the mapper does not tell.
    doubted : OccupancyGrid or None
        The belief-only cells of the prior obstacles (8-connected components of the prior's
        occupied cells) of which some cell was sensed free (:meth:`_BaseMapper.doubted_mask`);
        None when the mapper does not tell.
    observed : OccupancyGrid or None
        The cells sensed at least once, free or occupied (:meth:`_BaseMapper.sensed_mask`);
        None when the mapper does not tell.

    Equality compares ``changed``, ``bbox`` and ``n_changed_cells`` only.
    """

    changed: bool
    bbox: tuple[float, float, float, float] | None
    n_changed_cells: int
    belief_only: OccupancyGrid | None = field(default=None, compare=False)
    prior_confidence: float = field(default=1.0, compare=False)
    sensed_occupied: OccupancyGrid | None = field(default=None, compare=False)
    doubted: OccupancyGrid | None = field(default=None, compare=False)
    observed: OccupancyGrid | None = field(default=None, compare=False)


class Mapper(Protocol):
    """What the simulation and planner use of a mapper."""

    def update(self, robot_positions: ArrayLike) -> MapUpdate: ...

    def occupancy_probability(self) -> np.ndarray: ...

    def obstacle_map(self) -> OccupancyGrid: ...

    def sensed_mask(self) -> np.ndarray: ...

    def belief_only_mask(self) -> np.ndarray: ...


class _BaseMapper:
    """Sensing, bookkeeping of observed cells and the MapUpdate contract."""

    kind = "base"

    def __init__(
        self,
        truth: OccupancyGrid,
        prior: OccupancyGrid,
        sensor_radius: float,
        occlusion: bool,
    ) -> None:
        if not isinstance(truth, OccupancyGrid) or not isinstance(prior, OccupancyGrid):
            raise TypeError("truth and prior must be OccupancyGrid instances")
        if (
            truth.shape != prior.shape
            or truth.resolution != prior.resolution
            or truth.origin != prior.origin
        ):
            raise ValueError(
                f"prior must have the geometry of truth: truth shape {truth.shape}, resolution "
                f"{truth.resolution}, origin {truth.origin}; prior shape {prior.shape}, "
                f"resolution {prior.resolution}, origin {prior.origin}"
            )
        if not (
            isinstance(sensor_radius, numbers.Real)
            and not isinstance(sensor_radius, bool)
            and math.isfinite(sensor_radius)
            and sensor_radius > 0
        ):
            raise ValueError(
                f"sensor_radius must be a positive finite number, got {sensor_radius!r}"
            )
        self.truth = truth
        self.prior = prior
        self.sensor_radius = float(sensor_radius)
        self.occlusion = bool(occlusion)
        self._labels = truth.occupied.copy()  # the last observation of each observed cell
        self._stale = np.zeros(truth.shape, dtype=bool)  # observed cells whose truth changed
        self._observed = np.zeros(truth.shape, dtype=bool)
        self._map = prior.occupied.copy()
        self._map_grid: OccupancyGrid | None = prior
        self._last_map_grid: OccupancyGrid | None = prior
        self._updates = 0  # sensing updates so far
        self._seen_at = np.full(truth.shape, -1, dtype=np.int64)  # update of the last sensing
        self._freed_at = np.full(truth.shape, -1, dtype=np.int64)  # when found free (doubt)
        self._known_occupied = prior.occupied.copy()  # prior or ever sensed occupied
        self._near_freed = np.zeros(truth.shape, dtype=bool)
        self.prior_confidence = 1.0  # set by the subclasses from their parameters
        # The grids of the last MapUpdate, rebuilt only when their cells can have changed.
        self._belief_grid: OccupancyGrid | None = None
        self._sensed_grid: OccupancyGrid | None = None
        self._doubted: np.ndarray | None = None  # doubted_mask() as of the last update
        self._doubted_grid: OccupancyGrid | None = None
        self._observed_grid: OccupancyGrid | None = None
        self._near_box: tuple[int, int, int, int] | None = None  # window of _near_freed
        self._parts: tuple[np.ndarray, int] | None = None  # components of known | m

    # -- public API ----------------------------------------------------------------------
    def update(self, robot_positions: ArrayLike) -> MapUpdate:
        """Sense from the robots' positions and update the map.

        Parameters
        ----------
        robot_positions : array_like, shape (n, 2)

        Returns
        -------
        MapUpdate
            The cells of m changed by this call.
        """
        sensed = sensed_mask(
            self.truth,
            robot_positions,
            self.sensor_radius,
            occlusion=self.occlusion,
            truth=self.truth,
        )
        new = sensed & ~self._observed
        self._observed |= new
        relabelled = False
        if self._stale.any():  # re-sensed cells whose truth changed: forget, re-label
            relabel = sensed & self._stale
            relabelled = bool(relabel.any())
            self._labels[relabel] = self.truth.occupied[relabel]
            self._stale &= ~relabel
            new |= relabel
        self._updates += 1
        np.copyto(self._seen_at, self._updates, where=sensed)
        found_free = new & ~self._labels & self._known_occupied
        any_freed = bool(found_free.any())
        if any_freed:
            self._freed_at[found_free] = self._updates
            self._near_freed |= self._near_cells(found_free)
        found_occupied = new & self._labels & ~self._known_occupied
        any_found_occupied = bool(found_occupied.any())
        self._known_occupied |= found_occupied
        window = self._incorporate(sensed, new)
        changed, bbox, n_changed = self._changes(window)
        if changed:
            self._map_grid = None
        if changed or any_found_occupied:
            self._parts = None
        self._refresh_views(
            sensed,
            new,
            map_changed=changed,
            doubt_inputs_changed=changed or any_freed or any_found_occupied or relabelled,
        )
        return self._result(changed, bbox, n_changed)

    def _changes(
        self, window: tuple[np.ndarray, tuple[int, int, int, int]] | None
    ) -> tuple[bool, tuple[float, float, float, float] | None, int]:
        """(changed, bbox, n_changed) of m from the ``_incorporate`` result."""
        if window is None:
            return False, None, 0
        before, (r0, r1, c0, c1) = window
        diff = before[r0:r1, c0:c1] != self._map[r0:r1, c0:c1]
        n_changed = int(np.count_nonzero(diff))
        if n_changed == 0:
            return False, None, 0
        rows = np.flatnonzero(diff.any(axis=1))
        cols = np.flatnonzero(diff.any(axis=0))
        res = self.truth.resolution
        ox, oy = self.truth.origin
        bbox = (
            float(ox + (c0 + cols[0]) * res),
            float(oy + (r0 + rows[0]) * res),
            float(ox + (c0 + cols[-1] + 1) * res),
            float(oy + (r0 + rows[-1] + 1) * res),
        )
        return True, bbox, n_changed

    def _near_cells(self, cells: np.ndarray) -> np.ndarray:
        """Cells whose centre lies within the sensor radius of the centre of one of ``cells``
        (bool, (ny, nx), not empty), shape (ny, nx).

        The union over ``cells`` of cell-centre disks, so adding cells adds their disks: the
        distance transform runs on the window of ``cells`` padded by the radius only (cells
        outside it are farther than the radius from all of them) and equals the transform of
        the whole grid there (tests/test_mapping.py,
        ``test_near_cells_window_equals_the_whole_grid_transform``).
        """
        pad = int(math.floor(self.sensor_radius / self.truth.resolution)) + 1
        rows = np.flatnonzero(cells.any(axis=1))
        cols = np.flatnonzero(cells.any(axis=0))
        ny, nx = cells.shape
        r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, ny)
        c0, c1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, nx)
        distance = ndimage.distance_transform_edt(~cells[r0:r1, c0:c1])
        near = np.zeros(cells.shape, dtype=bool)
        near[r0:r1, c0:c1] = distance * self.truth.resolution <= self.sensor_radius
        if self._near_box is not None:
            b0, b1, d0, d1 = self._near_box
            r0, r1, c0, c1 = min(r0, b0), max(r1, b1), min(c0, d0), max(c1, d1)
        self._near_box = (int(r0), int(r1), int(c0), int(c1))
        return near

    def _refresh_views(
        self, sensed: np.ndarray, new: np.ndarray, *, map_changed: bool, doubt_inputs_changed: bool
    ) -> None:
        """Drop the cached MapUpdate grids whose cells this update can have changed."""
        if map_changed or (new & self.prior.occupied).any():
            self._belief_grid = None
        if map_changed or (new & self._map).any():
            self._sensed_grid = None
        if new.any():
            self._observed_grid = None
        # doubted_mask() changes with m, the components, the contradictions and the labels
        # (doubt_inputs_changed), and otherwise only at the cells sensed now: their seen_at
        # is now at least "since", so such a cell is doubted iff it was doubted before (an
        # unobserved cell's seen_at, -1, is below every "since") and it was sensed free.
        if self._doubted is None or doubt_inputs_changed:
            doubted = self.doubted_mask()
        else:
            doubted = self._doubted & ~(sensed & self._labels)
        if self._doubted is None or not np.array_equal(doubted, self._doubted):
            self._doubted = doubted
            self._doubted_grid = None

    def _result(
        self, changed: bool, bbox: tuple[float, float, float, float] | None, n_changed: int
    ) -> MapUpdate:
        res, origin = self.truth.resolution, self.truth.origin
        if self._belief_grid is None:
            self._belief_grid = OccupancyGrid(self.belief_only_mask(), res, origin)
        if self._sensed_grid is None:
            self._sensed_grid = OccupancyGrid(self._map & self._observed, res, origin)
        if self._doubted_grid is None:
            self._doubted_grid = OccupancyGrid(self._doubted, res, origin)
        if self._observed_grid is None:
            self._observed_grid = OccupancyGrid(self._observed.copy(), res, origin)
        return MapUpdate(
            changed,
            bbox,
            n_changed,
            self._belief_grid,
            self.prior_confidence,
            self._sensed_grid,
            self._doubted_grid,
            self._observed_grid,
        )

    def set_truth(self, truth: OccupancyGrid) -> None:
        """The world changed: sense ``truth`` (same geometry) from now on.

        Observed cells whose occupancy changed keep their old label until they are sensed
        again; then they are re-labelled and retrained like newly observed cells (see
        ``docs/decisions.md``, "the mapper forgets what it re-observes").
        """
        if not isinstance(truth, OccupancyGrid) or (
            truth.shape != self.truth.shape
            or truth.resolution != self.truth.resolution
            or truth.origin != self.truth.origin
        ):
            raise ValueError("truth must be an OccupancyGrid with the geometry of the old truth")
        changed = truth.occupied != self.truth.occupied
        self.truth = truth
        unobserved = changed & ~self._observed
        self._labels[unobserved] = truth.occupied[unobserved]
        self._stale |= changed & self._observed
        self._stale &= self._labels != truth.occupied  # a cell changed back is not stale
        self._truth_changed(changed)

    def _truth_changed(self, changed: np.ndarray) -> None:
        """Subclass hook: the truth of the cells ``changed`` (bool, (ny, nx)) changed."""

    def obstacle_map(self) -> OccupancyGrid:
        """The OMF m = (h > 0.5) as a grid with the geometry of ``truth``."""
        if self._map_grid is None:
            last = self._last_map_grid
            if last is None:
                self._map_grid = OccupancyGrid(self._map, self.truth.resolution, self.truth.origin)
            else:  # its distance field is updated from the last map's, around the changes
                self._map_grid = last.with_occupied(self._map)
            self._last_map_grid = self._map_grid
        return self._map_grid

    def observed_mask(self) -> np.ndarray:
        """Cells sensed at least once, shape (ny, nx) (a copy)."""
        return self._observed.copy()

    def sensed_mask(self) -> np.ndarray:
        """Cells whose state comes from a sensor (sensed at least once), shape (ny, nx)."""
        return self._observed.copy()

    def belief_only_mask(self) -> np.ndarray:
        """Cells occupied in m only by prior belief: occupied in m and in the prior, never
        sensed, shape (ny, nx). Sensing a cell removes it from this mask whatever it finds
        (free: m clears it; occupied: it becomes a sensed obstacle)."""
        return self._map & self.prior.occupied & ~self._observed

    def doubted_mask(self) -> np.ndarray:
        """Occupied cells of m that sensing has put in doubt, shape (ny, nx).

        A cell known occupied (by the prior or by an earlier sensing) and then sensed free
        contradicts its obstacle: the prior was wrong there, or the world changed. Every
        occupied cell of m in the same 8-connected component of the known-occupied and
        occupied cells that was not sensed since that contradiction, or was last sensed free,
        and lies within the sensor radius of a contradicted cell (what a robot sent there
        would see) is doubted (docs/decisions.md,
        "planning", "replan when a map change lowers the cost to go").
        """
        doubted = np.zeros(self.prior.shape, dtype=bool)
        if self._near_box is None:  # no contradiction yet
            return doubted
        if self._parts is None:
            self._parts = ndimage.label(
                self._known_occupied | self._map, structure=np.ones((3, 3), dtype=bool)
            )
        parts, n_parts = self._parts
        # Every contradicted cell and every cell near one lies in the window _near_box.
        r0, r1, c0, c1 = self._near_box
        freed_at = self._freed_at[r0:r1, c0:c1]
        freed = freed_at >= 0
        parts_w = parts[r0:r1, c0:c1]
        latest = np.full(n_parts + 1, -1, dtype=np.int64)
        np.maximum.at(latest, parts_w[freed], freed_at[freed])
        latest[0] = -1
        since = latest[parts_w]
        labels = self._labels[r0:r1, c0:c1]
        last_seen_free = self._observed[r0:r1, c0:c1] & ~labels  # m disagrees with the sensor
        stale = (since >= 0) & ((self._seen_at[r0:r1, c0:c1] < since) | last_seen_free)
        doubted[r0:r1, c0:c1] = self._map[r0:r1, c0:c1] & stale & self._near_freed[r0:r1, c0:c1]
        return doubted

    def occupancy_probability(self) -> np.ndarray:  # pragma: no cover - overridden
        raise NotImplementedError

    # -- to implement --------------------------------------------------------------------
    def _incorporate(
        self, sensed: np.ndarray, new: np.ndarray
    ) -> tuple[np.ndarray, tuple[int, int, int, int]] | None:
        """Learn from this sensing (``sensed`` cells, of which ``new`` were never seen or were
        just re-labelled).

        Returns (a copy of m before, window (r0, r1, c0, c1) holding every changed cell), or
        None if m cannot have changed.
        """
        raise NotImplementedError
