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
:math:`\hat\wp^*_{k+1}` (target PDF)               ``target_pdf`` (a :class:`~adoc_cvx.gmm.GMM`)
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
    (``far_field_grid``, 0.25 km; :class:`adoc_cvx.navigation.GridPathPlanner`, soft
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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage
from scipy.spatial import cKDTree

from adoc_cvx.ot import GMM
from adoc_cvx.params import Checks
from adoc_cvx.planning import GridPathPlanner
from adoc_cvx.world import OccupancyGrid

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
]

_TRUNCATE = 4.0  # gaussian_filter truncation, in standard deviations
_WINDOW_SIGMAS = 7.0  # target components are evaluated within this many sigmas (e^-24.5)


@dataclass(frozen=True)
class APFParams:
    """Parameters of the APF controller.

    Parameters
    ----------
    gamma : float
        Scattering strength :math:`\\gamma` of (53), in (0, 1].
    rho_obstacle : float
        Obstacle influence distance :math:`\\varrho` (km), > 0.
    rho_robot : float
        Robot-robot influence distance :math:`\\varphi` (km), > 0.
    w1 : float
        Weight of the (scaled, see the module notes) attraction, > 0. With the default 30 a
        robot pulled by a full-strength target-point force (norm ``w1``) settles 0.21 km from
        an obstacle; with a PDF target centred on an obstacle, 500 robots pressing on it keep
        their closest one about 0.11 km away (w1 = 100: 0.08 km, 1000: 0.04 km), while in free
        space the tracking of a PDF hardly changes for w1 in [10, 100].
    w2 : float
        Weight of the repulsion, >= 0.
    speed : float
        Robot speed :math:`v` (km/h) while moving, > 0.
    dt : float
        Time step :math:`\\Delta t` (h), > 0.
    kde_bandwidth : float
        Standard deviation ``h`` (km) of the Gaussian KDE kernel, >= ``density_resolution``.
        The default 0.25 km is about the spacing of the paper's 500 robots in their goal
        components and well below the planned components' spread (0.7 km for the
        collocation covariance 0.5 I), so it resolves the target without making the KDE noisy.
    density_resolution : float
        Cell side (km) of the grid on which the densities of (53) are computed, > 0.
        0.1 km gives h / res = 2.5 cells; the attraction gradient then matches the continuum
        closed form to within 1 % (0.3 % at 0.05 km).
    target_capture_radius : float
        Radius ``R`` (km) of the quadratic core of the per-robot target-point well, > 0.
    max_backtracks : int
        How many times the set of moving robots may be halved (stop rule, decision 6b)
        before every robot stops this step, >= 0.
    rho_floor : float
        Distances are clipped below at this value (km) before 1/rho, > 0 and below both
        influence radii.
    far_field_fraction : float
        Far-field rule (decision 10, beyond the paper), in [0, 1): a robot where the smoothed
        target density is below this fraction of its peak feels no attraction from (53), so
        it heads along the gradient of the log of the target mixture widened by
        ``far_field_bandwidth`` and re-weighted by each component's unfilled share
        (so surplus robots go where robots are missing), at the robot speed, projected like
        every step.
        0 disables the rule (the literal (53)).
    far_field_bandwidth : float
        Standard deviation (km) added to every target component for the far-field
        direction, > 0.
    surplus_tolerance : float
        Surplus rule (decision 10b, beyond the paper), in [0, 1]: when a target component
        holds more than its weight plus this share of the robots (each robot counted at its
        nearest component by Mahalanobis distance), its outermost robots beyond that share
        follow the far-field direction to the unfilled components. 1 disables the rule.
    far_field_grid : float
        Cell side (km) of the coarse grid on which far-field and surplus robots follow
        shortest paths to their component (decision 10c), >= 0; 0 heads straight along the
        log-gradient instead (robots then press against walls that stand in the way).
    clearance_cells : int
        Decision 11: steps are projected against the map dilated by this many cells
        (8-neighbourhood), >= 0; 0 projects against m_k itself.

    Raises
    ------
    ParameterError
        (a :class:`~adoc_cvx.exceptions.ConfigError`) listing every rejected value, each with
        its field name as data (``exc.issues``).
    """

    gamma: float = 1.0
    rho_obstacle: float = 0.3
    rho_robot: float = 0.1
    w1: float = 30.0
    w2: float = 1.0
    speed: float = 5.0
    dt: float = 0.01
    kde_bandwidth: float = 0.25
    density_resolution: float = 0.1
    target_capture_radius: float = 0.1
    max_backtracks: int = 20
    rho_floor: float = 1e-3
    far_field_fraction: float = 0.05
    far_field_bandwidth: float = 1.0
    surplus_tolerance: float = 0.01
    far_field_grid: float = 0.25
    clearance_cells: int = 1

    def __post_init__(self) -> None:
        # every rejected value is reported at once, each naming its field (ParameterError)
        check = Checks(self)
        check.number(
            "rho_obstacle",
            "rho_robot",
            "w1",
            "speed",
            "dt",
            "kde_bandwidth",
            "density_resolution",
            "target_capture_radius",
            "rho_floor",
            "far_field_bandwidth",
            rule="must be > 0",
            test=lambda v: v > 0,
        )
        check.number("gamma", rule="must satisfy 0 < gamma <= 1 (53)", test=lambda v: 0 < v <= 1)
        check.number("w2", rule="must be >= 0", test=lambda v: v >= 0)
        check.number("far_field_fraction", rule="must be in [0, 1)", test=lambda v: 0 <= v < 1)
        check.number(
            "far_field_grid", rule="must be >= 0 (0: straight lines)", test=lambda v: v >= 0
        )
        check.number(
            "surplus_tolerance",
            rule="must be in [0, 1] (1 disables the rule)",
            test=lambda v: 0 <= v <= 1,
        )
        check.integer(
            "max_backtracks", "clearance_cells", rule="must be >= 0", test=lambda v: v >= 0
        )
        if check.passed("rho_floor", "rho_obstacle", "rho_robot"):
            check.require(
                "rho_floor",
                self.rho_floor < min(self.rho_obstacle, self.rho_robot),
                f"must be below rho_obstacle ({self.rho_obstacle}) and rho_robot "
                f"({self.rho_robot})",
            )
        if check.passed("kde_bandwidth", "density_resolution"):
            check.require(
                "kde_bandwidth",
                self.kde_bandwidth >= self.density_resolution,
                f"must be at least density_resolution ({self.density_resolution}) so the grid "
                "resolves the kernel",
            )
        check.done()

    @property
    def step_length(self) -> float:
        """Distance (km) a moving robot covers in one step, ``speed * dt``."""
        return self.speed * self.dt


@dataclass(frozen=True)
class ControlStep:
    """Result of one control step.

    Attributes
    ----------
    velocities : ndarray, shape (N, 2)
        Applied velocities (km/h) after the speed rule and projection;
        ``new_positions = positions + velocities * dt``.
    moving : ndarray of bool, shape (N,)
        Robots that move this step (not stopped by the stop rule, not blocked).
    new_positions : ndarray, shape (N, 2)
    n_projected : int
        Robots whose step was changed by the projection (slid or blocked).
    projected : ndarray of bool, shape (N,)
        Which robots those are.
    potential_before, potential_after : float
        The potential ``U`` (see :meth:`APFController.potential`) at ``positions`` and at
        ``new_positions``; ``potential_after < potential_before`` unless no robot moves.
    n_backtracks : int
        How often the set of moving robots was halved (stop rule, decision 6b).
    status : str
        ``"moved"`` if any robot moves, ``"settled"`` if none does.
    """

    velocities: np.ndarray
    moving: np.ndarray
    new_positions: np.ndarray
    n_projected: int
    projected: np.ndarray
    potential_before: float
    potential_after: float
    n_backtracks: int = 0

    @property
    def status(self) -> str:
        """``"moved"`` or ``"settled"``."""
        return "moved" if bool(self.moving.any()) else "settled"


# ---------------------------------------------------------------------------------------
# density grid


@dataclass(frozen=True)
class DensityGrid:
    """A regular grid for the densities of (53); rows are y, like :class:`OccupancyGrid`.

    Parameters
    ----------
    origin : tuple of float
        Lower-left corner (x0, y0) of cell (0, 0), km.
    resolution : float
        Cell side, km.
    shape : tuple of int
        (ny, nx), each at least 3.
    """

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"resolution must be a positive number, got {self.resolution}")
        ny, nx = (int(s) for s in self.shape)
        if ny < 3 or nx < 3:
            raise ValueError(f"a density grid needs at least 3 x 3 cells, got shape {self.shape}")
        object.__setattr__(self, "shape", (ny, nx))
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))
        object.__setattr__(self, "resolution", float(self.resolution))

    @classmethod
    def covering(cls, extent: tuple[float, float, float, float], resolution: float) -> DensityGrid:
        """The grid of side ``resolution`` whose cells cover ``extent = (x0, x1, y0, y1)``."""
        x0, x1, y0, y1 = (float(e) for e in extent)
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"extent {extent} is empty")
        nx = max(3, math.ceil((x1 - x0) / resolution - 1e-9))
        ny = max(3, math.ceil((y1 - y0) / resolution - 1e-9))
        return cls((x0, y0), resolution, (ny, nx))

    @property
    def cell_area(self) -> float:
        """Area of one cell, km^2."""
        return self.resolution**2

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates ``xs (nx,)``, ``ys (ny,)``."""
        ny, nx = self.shape
        res = self.resolution
        return (
            self.origin[0] + (np.arange(nx) + 0.5) * res,
            self.origin[1] + (np.arange(ny) + 0.5) * res,
        )

    def _stencil(self, points: np.ndarray):
        """Triangular-shaped-cloud (quadratic B-spline) stencils along x and y.

        For each axis: node indices (n, 3), weights (n, 3), weight derivatives per km (n, 3)
        and a mask of points not clamped. Points closer than one cell centre to the grid's
        edge are clamped onto the second outermost centre (zero gradient there).
        """
        ny, nx = self.shape
        res = self.resolution
        out = []
        for coord, size, origin in (
            (points[:, 0], nx, self.origin[0]),
            (points[:, 1], ny, self.origin[1]),
        ):
            f = (coord - origin) / res - 0.5
            free = (f > 1.0) & (f < size - 2.0)
            f = np.clip(f, 1.0, size - 2.0)
            centre = np.rint(f).astype(np.intp)
            d = f - centre  # in [-1/2, 1/2]
            weights = np.column_stack([0.5 * (0.5 - d) ** 2, 0.75 - d**2, 0.5 * (0.5 + d) ** 2])
            slopes = np.column_stack([d - 0.5, -2.0 * d, 0.5 + d]) / res
            out.append((centre[:, None] + np.arange(-1, 2), weights, slopes, free))
        return out

    def deposit(self, points: ArrayLike) -> np.ndarray:
        """Triangular-shaped-cloud counts of the points, shape (ny, nx), summing to
        ``len(points)``."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        ny, nx = self.shape
        (ix, wx, _, _), (iy, wy, _, _) = self._stencil(p)
        flat = (iy[:, :, None] * nx + ix[:, None, :]).ravel()
        weights = (wy[:, :, None] * wx[:, None, :]).ravel()
        return np.bincount(flat, weights=weights, minlength=ny * nx).reshape(ny, nx)

    def interpolate(self, field: np.ndarray, points: ArrayLike) -> np.ndarray:
        """Quadratic B-spline interpolant of a (ny, nx) field at points (n, 2); the adjoint of
        :meth:`deposit`."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        (ix, wx, _, _), (iy, wy, _, _) = self._stencil(p)
        values = field[iy[:, :, None], ix[:, None, :]]
        return np.einsum("nab,na,nb->n", values, wy, wx)

    def interpolate_gradient(self, field: np.ndarray, points: ArrayLike) -> np.ndarray:
        """Exact gradient (n, 2) of :meth:`interpolate` (continuous in the points)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        (ix, wx, sx, free_x), (iy, wy, sy, free_y) = self._stencil(p)
        values = field[iy[:, :, None], ix[:, None, :]]
        gx = np.einsum("nab,na,nb->n", values, wy, sx)
        gy = np.einsum("nab,na,nb->n", values, sy, wx)
        return np.column_stack([gx * free_x, gy * free_y])

    def smooth(self, field: np.ndarray, bandwidth: float) -> np.ndarray:
        """Convolution with a Gaussian kernel (zero padding) whose variance is
        ``bandwidth**2 - resolution**2 / 4``: together with the variance res^2/4 that one
        deposit or interpolation adds, the net kernel has standard deviation ``bandwidth``."""
        variance = bandwidth**2 - 0.25 * self.resolution**2
        if variance <= 0:
            raise ValueError(
                f"bandwidth {bandwidth} km is too small for grid resolution {self.resolution} km"
            )
        return ndimage.gaussian_filter(
            field,
            sigma=math.sqrt(variance) / self.resolution,
            mode="constant",
            cval=0.0,
            truncate=_TRUNCATE,
        )

    def sample_gmm(self, gmm: GMM) -> np.ndarray:
        """The mixture density at the cell centres, shape (ny, nx).

        Axis-aligned components are evaluated together as one separable matrix product;
        the others one by one, each inside a window of 7 standard deviations.
        """
        if gmm.dim != 2:
            raise ValueError(f"the target PDF must be two-dimensional, got dim {gmm.dim}")
        xs, ys = self.cell_centers()
        covs = gmm.covariances
        det = covs[:, 0, 0] * covs[:, 1, 1] - covs[:, 0, 1] ** 2
        norm = gmm.weights / (2.0 * np.pi * np.sqrt(det))
        scale = np.maximum(np.abs(covs[:, 0, 0]), np.abs(covs[:, 1, 1]))
        diagonal = np.abs(covs[:, 0, 1]) <= 1e-12 * scale
        out = np.zeros(self.shape)
        if diagonal.any():
            mu = gmm.means[diagonal]
            fx = np.exp(-0.5 * (xs[:, None] - mu[None, :, 0]) ** 2 / covs[diagonal, 0, 0])
            fy = np.exp(-0.5 * (ys[:, None] - mu[None, :, 1]) ** 2 / covs[diagonal, 1, 1])
            out += (fy * norm[diagonal]) @ fx.T
        res = self.resolution
        for comp in np.flatnonzero(~diagonal):  # loop over non-axis-aligned components only
            mx, my = gmm.means[comp]
            half = _WINDOW_SIGMAS * math.sqrt(np.linalg.eigvalsh(covs[comp])[-1])
            c0 = max(0, math.floor((mx - half - self.origin[0]) / res))
            c1 = min(self.shape[1], math.ceil((mx + half - self.origin[0]) / res) + 1)
            r0 = max(0, math.floor((my - half - self.origin[1]) / res))
            r1 = min(self.shape[0], math.ceil((my + half - self.origin[1]) / res) + 1)
            if c0 >= c1 or r0 >= r1:
                continue
            prec = np.linalg.inv(covs[comp])
            dx = xs[c0:c1][None, :] - mx
            dy = ys[r0:r1][:, None] - my
            maha = prec[0, 0] * dx**2 + 2.0 * prec[0, 1] * dx * dy + prec[1, 1] * dy**2
            out[r0:r1, c0:c1] += norm[comp] * np.exp(-0.5 * maha)
        return out


# ---------------------------------------------------------------------------------------
# potentials and gradients


def _as_positions(positions: ArrayLike, name: str = "positions") -> np.ndarray:
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        bad = int(np.flatnonzero(~np.isfinite(p).all(axis=1))[0])
        raise ValueError(f"{name}[{bad}] is not finite: {p[bad].tolist()}")
    return p


@dataclass(frozen=True)
class _AttractionField:
    smoothed_residual: np.ndarray  # s = G r on the grid, (ny, nx)
    target_norm2: float  # int phi*^2 on the grid
    value: float  # U_att on the grid


def _attraction_field(
    positions: np.ndarray,
    target_on_grid: np.ndarray,
    smoothed_target: np.ndarray,
    grid: DensityGrid,
    gamma: float,
    bandwidth: float,
) -> _AttractionField:
    n = positions.shape[0]
    area = grid.cell_area
    density = grid.deposit(positions) / (max(n, 1) * area)
    kde = grid.smooth(density, bandwidth)  # phi_tilde at the cell centres
    residual = target_on_grid - gamma * kde  # r of (53)
    value = float(area * np.sum(residual**2))
    smoothed = smoothed_target - gamma * grid.smooth(kde, bandwidth)  # G r
    return _AttractionField(smoothed, float(area * np.sum(target_on_grid**2)), value)


def attraction_potential(
    positions: ArrayLike,
    target_pdf: GMM,
    grid: DensityGrid,
    *,
    gamma: float = 1.0,
    bandwidth: float = 0.25,
) -> float:
    r"""The attractive potential (53) on a grid, unscaled.

    :math:`U_{att} = \Delta A\sum_c [\hat\wp^*(x_c) - \gamma\tilde\wp(x_c)]^2`, where
    :math:`\tilde\wp` is the Gaussian KDE (std ``bandwidth``) of the positions, computed by a
    cloud-in-cell deposit and ``gaussian_filter``.

    Parameters
    ----------
    positions : array_like, shape (N, 2)
    target_pdf : GMM
        Two-dimensional target density.
    grid : DensityGrid
    gamma, bandwidth : float

    Returns
    -------
    float
    """
    p = _as_positions(positions)
    a = grid.sample_gmm(target_pdf)
    return _attraction_field(p, a, grid.smooth(a, bandwidth), grid, gamma, bandwidth).value


def attraction_gradient(
    positions: ArrayLike,
    target_pdf: GMM,
    grid: DensityGrid,
    *,
    gamma: float = 1.0,
    bandwidth: float = 0.25,
) -> np.ndarray:
    r"""Exact gradient of :func:`attraction_potential` with respect to each position.

    :math:`\partial U_{att}/\partial y_i = -\frac{2\gamma}{N}\nabla\overline{(G r)}(y_i)`
    (bilinear interpolant of the smoothed residual).

    Returns
    -------
    ndarray, shape (N, 2)
    """
    p = _as_positions(positions)
    a = grid.sample_gmm(target_pdf)
    field = _attraction_field(p, a, grid.smooth(a, bandwidth), grid, gamma, bandwidth)
    n = max(p.shape[0], 1)
    return -(2.0 * gamma / n) * grid.interpolate_gradient(field.smoothed_residual, p)


def _obstacle_terms(
    distance: np.ndarray, rho_obstacle: float, rho_floor: float
) -> tuple[np.ndarray, np.ndarray]:
    """U_obs and dU_obs/drho for distances (n,)."""
    rho = np.maximum(distance, rho_floor)
    active = distance <= rho_obstacle
    excess = np.where(active, 1.0 / rho - 1.0 / rho_obstacle, 0.0)
    return 0.5 * excess**2, -excess / rho**2


def obstacle_potential(
    positions: ArrayLike,
    obstacle_map: OccupancyGrid,
    *,
    rho_obstacle: float = 0.3,
    rho_floor: float = 1e-3,
) -> np.ndarray:
    r"""Per-robot obstacle potential :math:`U_{obs}^i = \frac12(1/\rho_i - 1/\varrho)^2
    1(\rho_i \le \varrho)`, with :math:`\rho_i` the map's distance to the nearest occupied cell
    or the region boundary, clipped below at ``rho_floor``.

    Returns
    -------
    ndarray, shape (N,)
    """
    p = _as_positions(positions)
    value, _ = _obstacle_terms(obstacle_map.distance_to_obstacle(p), rho_obstacle, rho_floor)
    return value


def obstacle_gradient(
    positions: ArrayLike,
    obstacle_map: OccupancyGrid,
    *,
    rho_obstacle: float = 0.3,
    rho_floor: float = 1e-3,
) -> np.ndarray:
    r"""Gradient :math:`-(1/\rho - 1/\varrho)\rho^{-2}\nabla\rho` of :func:`obstacle_potential`.

    Returns
    -------
    ndarray, shape (N, 2)
    """
    p = _as_positions(positions)
    dist, dgrad = obstacle_map.distance_and_gradient(p)
    _, slope = _obstacle_terms(dist, rho_obstacle, rho_floor)
    return slope[:, None] * dgrad


@dataclass(frozen=True)
class _Pairs:
    i: np.ndarray
    j: np.ndarray
    diff: np.ndarray  # y_i - y_j, (P, 2)
    dist: np.ndarray  # (P,)


def _robot_pairs(positions: np.ndarray, radius: float, tree: cKDTree | None = None) -> _Pairs:
    if positions.shape[0] < 2:
        empty = np.zeros(0, dtype=np.intp)
        return _Pairs(empty, empty, np.zeros((0, 2)), np.zeros(0))
    tree = cKDTree(positions) if tree is None else tree
    pairs = tree.query_pairs(radius, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    diff = positions[i] - positions[j]
    return _Pairs(i, j, diff, np.sqrt(np.einsum("pk,pk->p", diff, diff)))


def _robot_terms(
    distance: np.ndarray, rho_robot: float, rho_floor: float
) -> tuple[np.ndarray, np.ndarray]:
    """U_rob (54) and dU_rob/drho for pair distances."""
    return _obstacle_terms(distance, rho_robot, rho_floor)


def robot_repulsion_potential(
    positions: ArrayLike, *, rho_robot: float = 0.1, rho_floor: float = 1e-3
) -> float:
    r"""Total robot-robot repulsion :math:`\sum_{i \ne \ell} U_{rob}^{i,\ell}` of (54)/(56),
    over ordered pairs (each unordered pair counts twice).

    Returns
    -------
    float
    """
    p = _as_positions(positions)
    pairs = _robot_pairs(p, rho_robot)
    value, _ = _robot_terms(pairs.dist, rho_robot, rho_floor)
    return float(2.0 * value.sum())


def _robot_gradient_from_pairs(
    pairs: _Pairs, n: int, rho_robot: float, rho_floor: float
) -> np.ndarray:
    _, slope = _robot_terms(pairs.dist, rho_robot, rho_floor)
    coincident = pairs.dist <= 0
    direction = pairs.diff / np.where(coincident, 1.0, pairs.dist)[:, None]
    direction[coincident] = (1.0, 0.0)  # coincident robots: push apart along x
    force = 2.0 * slope[:, None] * direction  # d/dy_i of 2 U_rob(|y_i - y_j|)
    grad = np.empty((n, 2))
    for k in range(2):
        grad[:, k] = np.bincount(pairs.i, weights=force[:, k], minlength=n) - np.bincount(
            pairs.j, weights=force[:, k], minlength=n
        )
    return grad


def robot_repulsion_gradient(
    positions: ArrayLike, *, rho_robot: float = 0.1, rho_floor: float = 1e-3
) -> np.ndarray:
    """Gradient of :func:`robot_repulsion_potential` with respect to each position.

    Returns
    -------
    ndarray, shape (N, 2)
    """
    p = _as_positions(positions)
    return _robot_gradient_from_pairs(_robot_pairs(p, rho_robot), p.shape[0], rho_robot, rho_floor)


def target_points_potential(
    positions: ArrayLike, target_points: ArrayLike, *, capture_radius: float = 0.1
) -> np.ndarray:
    r"""Per-robot target-point well :math:`\psi(d) = d^2/(2R)` (d <= R), :math:`d - R/2`
    beyond, :math:`d = \|x_i - p_i\|`.

    Returns
    -------
    ndarray, shape (N,)
    """
    p = _as_positions(positions)
    q = _as_positions(target_points, "target_points")
    d = np.linalg.norm(p - q, axis=1)
    r = capture_radius
    return np.where(d <= r, 0.5 * d**2 / r, d - 0.5 * r)


def target_points_gradient(
    positions: ArrayLike, target_points: ArrayLike, *, capture_radius: float = 0.1
) -> np.ndarray:
    """Gradient ``(x_i - p_i) / max(d_i, R)`` of :func:`target_points_potential`.

    Returns
    -------
    ndarray, shape (N, 2)
    """
    p = _as_positions(positions)
    q = _as_positions(target_points, "target_points")
    diff = p - q
    d = np.linalg.norm(diff, axis=1)
    return diff / np.maximum(d, capture_radius)[:, None]


# ---------------------------------------------------------------------------------------
# projection


def _segment_blocked(
    start: np.ndarray,
    step: np.ndarray,
    obstacle_map: OccupancyGrid,
    start_occupied: np.ndarray,
    n_samples: int,
) -> np.ndarray:
    """Whether any sample of each segment start + t*step (t in (0, 1]) is forbidden."""
    t = np.arange(1, n_samples + 1) / n_samples
    pts = (start[:, None, :] + t[None, :, None] * step[:, None, :]).reshape(-1, 2)
    rows, cols, inside = obstacle_map.cell_index(pts)
    occupied = obstacle_map.occupied[rows, cols]
    forbidden = ~inside | (occupied & ~np.repeat(start_occupied, n_samples))
    return forbidden.reshape(-1, n_samples).any(axis=1)


def project_steps(
    positions: ArrayLike, steps: ArrayLike, obstacle_map: OccupancyGrid
) -> tuple[np.ndarray, np.ndarray]:
    """Keep steps out of occupied cells and inside the region by sliding.

    Each segment ``x -> x + step`` is sampled every half map cell. A step that enters a cell
    occupied in ``obstacle_map`` or leaves the grid is replaced by its x-only or y-only
    component (the longer one that stays free), else by zero. A robot standing in an occupied
    cell is only kept inside the region.

    Parameters
    ----------
    positions, steps : array_like, shape (N, 2)
        Current positions and intended displacements (km).
    obstacle_map : OccupancyGrid

    Returns
    -------
    new_positions : ndarray, shape (N, 2)
    projected : ndarray of bool, shape (N,)
        Robots whose step was changed.
    """
    p = _as_positions(positions)
    s = _as_positions(steps, "steps")
    if s.shape != p.shape:
        raise ValueError(f"steps has shape {s.shape}, positions {p.shape}")
    n = p.shape[0]
    if n == 0:
        return p.copy(), np.zeros(0, dtype=bool)
    length = np.abs(s).sum(axis=1)  # L1 bounds the segment's cell crossings
    n_samples = max(1, math.ceil(float(length.max()) / (0.5 * obstacle_map.resolution)))
    rows, cols, inside = obstacle_map.cell_index(p)
    start_occupied = inside & obstacle_map.occupied[rows, cols]
    blocked = (length > 0) & _segment_blocked(p, s, obstacle_map, start_occupied, n_samples)
    new = p + s
    if blocked.any():
        b = np.flatnonzero(blocked)
        sx = np.column_stack([s[b, 0], np.zeros(b.size)])
        sy = np.column_stack([np.zeros(b.size), s[b, 1]])
        ok_x = ~_segment_blocked(p[b], sx, obstacle_map, start_occupied[b], n_samples)
        ok_y = ~_segment_blocked(p[b], sy, obstacle_map, start_occupied[b], n_samples)
        prefer_x = np.abs(s[b, 0]) >= np.abs(s[b, 1])
        use_x = ok_x & (prefer_x | ~ok_y)
        use_y = ok_y & ~use_x
        slide = np.where(use_x[:, None], sx, np.where(use_y[:, None], sy, 0.0))
        new[b] = p[b] + slide
    return new, blocked


# ---------------------------------------------------------------------------------------
# controller


_LINE_OF_SIGHT_KM = 2.0


def _component_shares(
    positions: np.ndarray, target: GMM
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each robot's nearest target component (smallest Mahalanobis distance), that squared
    distance, and the share of robots per component.

    Returns
    -------
    nearest : ndarray of int, shape (N,)
    mahalanobis2 : ndarray, shape (N,)
    share : ndarray, shape (C,)
    """
    prec = np.linalg.inv(target.covariances)
    diff = positions[:, None, :] - target.means[None, :, :]
    maha = np.einsum("nci,cij,ncj->nc", diff, prec, diff)
    nearest = np.argmin(maha, axis=1)
    share = np.bincount(nearest, minlength=target.n_components) / positions.shape[0]
    return nearest, maha[np.arange(positions.shape[0]), nearest], share


#: With a final target a robot fills a component only inside its 99 % ellipse (the chi^2_2
#: quantile), so a crowd stuck just outside a component does not make it look full.
_FILLED_MAHALANOBIS2 = 9.2103


def _deficit_target(
    positions: np.ndarray,
    target: GMM,
    *,
    inside_only: bool = False,
    shares: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> GMM:
    """The target re-weighted by how much of each component is still unfilled.

    Robots are assigned to the component of smallest Mahalanobis distance (with
    ``inside_only``, counted only inside its 99 % ellipse); component c keeps weight
    max(w_c - share_c, 0). When nothing is unfilled the target itself is returned.
    ``shares`` is :func:`_component_shares` of the same positions and target, if already
    computed this step.
    """
    nearest, maha, share = _component_shares(positions, target) if shares is None else shares
    if inside_only:
        inside = maha <= _FILLED_MAHALANOBIS2
        share = np.bincount(nearest[inside], minlength=target.n_components) / positions.shape[0]
    deficit = np.clip(target.weights - share, 0.0, None)
    if deficit.sum() <= 1e-12:
        return target
    return GMM(deficit, target.means, target.covariances, normalize=True)


def _surplus_robots(
    positions: np.ndarray,
    target: GMM,
    *,
    tolerance: float,
    shares: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Indices of the surplus robots (decision 10b): for every target component holding
    more than its weight plus ``tolerance`` of the robots (nearest by Mahalanobis distance),
    the outermost robots beyond that share, farthest first. Sorted ascending. ``shares`` as
    for :func:`_deficit_target`."""
    n = positions.shape[0]
    nearest, maha, share = _component_shares(positions, target) if shares is None else shares
    excess = np.floor((share - target.weights - tolerance) * n + 1e-9).astype(np.intp)
    excess = np.clip(excess, 0, None)
    if not excess.any():
        return np.zeros(0, dtype=np.intp)
    order = np.lexsort((-maha, nearest))  # by component, outermost first
    counts = np.bincount(nearest, minlength=target.n_components)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(n) - starts[nearest[order]]
    return np.sort(order[rank < excess[nearest[order]]])


def _far_field_log_gradient(
    points: np.ndarray, target: GMM, bandwidth: float
) -> tuple[np.ndarray, np.ndarray]:
    """Gradient of log sum_c w_c N(x; mu_c, Sigma_c + bandwidth^2 I), shape (n, 2), and the
    component of largest responsibility, shape (n,). Log-space responsibilities, so both are
    defined at any distance from the target."""
    covs = target.covariances + bandwidth**2 * np.eye(2)
    prec = np.linalg.inv(covs)
    diff = points[:, None, :] - target.means[None, :, :]
    pull = -np.einsum("cij,ncj->nci", prec, diff)
    maha = -np.einsum("nci,nci->nc", diff, pull)
    _, logdet = np.linalg.slogdet(covs)
    log_r = np.log(np.maximum(target.weights, 1e-300))[None, :] - 0.5 * (maha + logdet[None, :])
    log_r -= log_r.max(axis=1, keepdims=True)
    resp = np.exp(log_r)
    resp /= resp.sum(axis=1, keepdims=True)
    return np.einsum("nc,nci->ni", resp, pull), np.argmax(resp, axis=1)


def _unit(vectors: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length; zero rows stay zero."""
    norm = np.linalg.norm(vectors, axis=1, keepdims=True)
    return np.where(norm > 0, vectors / np.maximum(norm, 1e-300), 0.0)


def _far_field_direction(points: np.ndarray, target: GMM, bandwidth: float) -> np.ndarray:
    """Unit vectors along the gradient of log sum_c w_c N(x; mu_c, Sigma_c + bandwidth^2 I),
    shape (n, 2); zero where the gradient vanishes."""
    return _unit(_far_field_log_gradient(points, target, bandwidth)[0])


def _kernel_self_term(step: float, bandwidth: float) -> float:
    """||K_h(. - y - delta) - K_h(. - y)||^2 for |delta| = step (2-D Gaussians)."""
    return (
        2.0 * (1.0 - math.exp(-(step**2) / (4.0 * bandwidth**2))) / (4.0 * math.pi * bandwidth**2)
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
        self._far_paths: GridPathPlanner | None = None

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
        cells = int(self.params.clearance_cells)
        if cells == 0:
            return obstacle_map
        cache = self._clearance_cache
        if cache is not None and cache[0] is obstacle_map:
            return cache[1]
        occ = obstacle_map.occupied
        if occ.any():
            occ = ndimage.binary_dilation(occ, structure=np.ones((3, 3), bool), iterations=cells)
        inflated = OccupancyGrid(occ, obstacle_map.resolution, obstacle_map.origin)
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

    def _far_field_steps(self, points, target: GMM, obstacle_map: OccupancyGrid) -> np.ndarray:
        """Unit directions of far-field robots (decisions 10, 10c): toward the component of
        largest deficit-weighted responsibility, along a shortest path of the coarse grid of
        ``obstacle_map`` (or straight along the log-gradient when ``far_field_grid`` is 0)."""
        prm = self.params
        log_grad, component = _far_field_log_gradient(points, target, prm.far_field_bandwidth)
        if prm.far_field_grid <= 0:
            return _unit(log_grad)
        paths = self._far_paths
        if paths is None:
            paths = GridPathPlanner(
                target.means, resolution=prm.far_field_grid, clearance=prm.rho_obstacle
            )
            self._far_paths = paths
        paths.set_goals(target.means)
        paths.update(obstacle_map)
        # where the next stretch toward the component is in the open, go straight (the grid's
        # 8 directions would zigzag); elsewhere follow the shortest path
        clear = paths.line_of_sight(points, target.means[component], max_length=_LINE_OF_SIGHT_KM)
        direction = _unit(log_grad)
        hidden = ~clear
        if hidden.any():
            ways = paths.waypoints(points[hidden], component[hidden], keep_lanes=False)
            direction[hidden] = _unit(ways - points[hidden])
        return direction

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

    def _gradient(self, p, obstacle_map, target_pdf, points):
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
        return grad, att_delta, obs_value, pairs, tree, u_now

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

        Returns
        -------
        ControlStep
        """
        p, points = self._check_inputs(positions, obstacle_map, target_pdf, target_points)
        prm = self.params
        n = p.shape[0]
        if n == 0:
            empty = np.zeros((0, 2))
            return ControlStep(empty, np.zeros(0, bool), empty, 0, np.zeros(0, bool), 0.0, 0.0, 0)
        grad, att_delta, obs_value, pairs, tree, u_now = self._gradient(
            p, obstacle_map, target_pdf, points
        )
        norm = np.linalg.norm(grad, axis=1)
        candidate = np.flatnonzero(np.isfinite(norm) & (norm > 0))
        direction = np.zeros((n, 2))
        direction[candidate] = -grad[candidate] / norm[candidate, None]
        ell = prm.step_length
        # decision 6a: a robot moves only if its full step lowers U with the others frozen
        gain = np.zeros(n)
        if candidate.size:
            trial = p[candidate] + ell * direction[candidate]
            gain[candidate] = -self._single_move_change(
                p, candidate, trial, obstacle_map, att_delta, obs_value, pairs, tree
            )
        # nearest components and shares, computed once for the surplus rule and the deficit
        shares = None if target_pdf is None else _component_shares(p, target_pdf)
        far = self._far_robots(p, obstacle_map, target_pdf, shares)
        gain[far] = 0.0
        movers = np.flatnonzero(gain > 0)
        movers = movers[np.argsort(-gain[movers], kind="stable")]  # largest gain first
        steps = np.zeros((n, 2))
        steps[movers] = ell * direction[movers]
        blocking_map = self.clearance_map(obstacle_map)
        proposal, projected_all = project_steps(p, steps, blocking_map)
        proposal[~projected_all] = p[~projected_all] + steps[~projected_all]
        # decision 6b: the swarm's move must lower U; else keep the better half of the movers
        chosen = movers
        u_after = u_now
        n_backtracks = 0
        if points is not None:
            # decision 12: per-robot targets use the paper's constant-speed rule: every robot
            # not yet within half a step of its target moves at v along -grad U
            away = np.linalg.norm(points - p, axis=1) > 0.5 * ell
            pushed = np.zeros(n, dtype=bool)
            if pairs.i.size:
                pushed[pairs.i] = True
                pushed[pairs.j] = True
            chosen = candidate[away[candidate] | pushed[candidate]]
            steps = np.zeros((n, 2))
            steps[chosen] = ell * direction[chosen]
            proposal, projected_all = project_steps(p, steps, blocking_map)
            proposal[~projected_all] = p[~projected_all] + steps[~projected_all]
            trial_positions = p.copy()
            trial_positions[chosen] = proposal[chosen]
            u_after = self._potential_value(trial_positions, obstacle_map, target_pdf, points)
        for attempt in range(prm.max_backtracks + 1 if points is None else 0):
            if chosen.size == 0:
                break
            new_positions = p.copy()
            new_positions[chosen] = proposal[chosen]
            u_try = self._potential_value(new_positions, obstacle_map, target_pdf, points)
            if u_try < u_now:
                u_after = u_try
                break
            n_backtracks = attempt + 1
            chosen = chosen[: chosen.size // 2]
        else:
            if points is None:  # every halving failed (a loop of zero rounds keeps `chosen`)
                chosen = chosen[:0]
        move = np.zeros(n, dtype=bool)
        move[chosen] = True
        if far.size:  # decision 10: stragglers head for the target, whatever U does
            direction[far] = self._far_field_steps(
                p[far],
                _deficit_target(p, target_pdf, inside_only=final_target, shares=shares),
                obstacle_map,
            )
            far_steps = np.zeros((n, 2))
            far_steps[far] = ell * direction[far]
            far_prop, far_proj = project_steps(p, far_steps, blocking_map)
            far_prop[~far_proj] = p[~far_proj] + far_steps[~far_proj]
            proposal[far] = far_prop[far]
            projected_all[far] = far_proj[far]
            move[far] = np.any(direction[far] != 0, axis=1)
        projected = projected_all & move
        velocities = np.zeros((n, 2))
        velocities[move] = prm.speed * direction[move]
        velocities[projected] = (proposal[projected] - p[projected]) / prm.dt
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
            potential_before=u_now,
            potential_after=u_after,
            n_backtracks=n_backtracks,
        )
