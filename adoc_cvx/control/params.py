"""Parameters and results of the APF controller (:mod:`adoc_cvx.control`).

The numbered decisions that the parameters' docstrings cite are in the package docstring of
:mod:`adoc_cvx.control`.

Decisions (docs/decisions.md, "control"):

13. gamma is 1 by default
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from adoc_cvx.params import Checks

__all__ = ["APFParams", "ControlStep"]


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


def _as_positions(positions: ArrayLike, name: str = "positions") -> np.ndarray:
    """``positions`` as a finite float array of shape (N, 2), else ValueError naming it."""
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        bad = int(np.flatnonzero(~np.isfinite(p).all(axis=1))[0])
        raise ValueError(f"{name}[{bad}] is not finite: {p[bad].tolist()}")
    return p


def _row_norms(v: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(v, axis=-1)`` of an (..., 2) array: the same values (``sqrt(x*x +
    y*y)`` is what the norm computes for two components) without its overhead."""
    x, y = v[..., 0], v[..., 1]
    return np.sqrt(x * x + y * y)


def _row_dots(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(a * b).sum(axis=-1)`` of (..., 2) arrays, the same values."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
