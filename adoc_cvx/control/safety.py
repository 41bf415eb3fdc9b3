r"""The safety layer: robot bodies and steps that never cross a known obstacle, by construction.

Whatever law proposes the robots' next positions (the APF controller of every method), the
simulator hands the proposal to :func:`enforce_safety`, which only ever *shortens* steps:
robot ``i`` moves to :math:`x_i + \alpha_i (\hat x_i - x_i)` with a step fraction
:math:`\alpha_i \in [0, 1]`. Robots may slow down or wait (speed :math:`\le v`), never speed
up or turn.

Decisions (docs/decisions.md, "control"):

* robot bodies and a safety layer (`robots.radius`, `control/safety.py`)


Guarantee
---------
During the step robot ``i`` is at :math:`x_i(t) = x_i + t\,\alpha_i d_i`,
:math:`t \in [0, 1]`, :math:`d_i = \hat x_i - x_i` (straight, constant speed). A pair
*conflicts* when :math:`\min_t |x_j(t) - x_i(t)| < \min(s, |x_j - x_i|)`, with
:math:`s = 2r(1 + 10^{-9})` (the margin absorbs round-off in the next step's differences),
computed in closed form (the minimum of a quadratic in ``t``). A step is *blocked* when it
touches an occupied cell of the known map :math:`m_k` (other than an occupied start cell)
or ends outside the region (:meth:`~adoc_cvx.world.OccupancyGrid.segments_touch_occupied`,
exact, no sampling). Then:

1. :math:`\alpha = 1`; up to ``max_halvings`` rounds halve :math:`\alpha` of every robot
   *involved*: with a blocked step, or at fault in a conflicting pair, i.e. moving toward the
   other robot (:math:`\alpha_i d_i \cdot (x_j - x_i) > 0`; a robot moving away from the
   other, e.g. the one ahead in a queue, keeps its step);
2. then, while any robot is involved, all involved robots get :math:`\alpha = 0`.

Claim: on return no pair conflicts and no step is blocked; hence if no two robots are
closer than :math:`2r` at the start of the step, none is at any time during it or at its
end. Proof: a robot with :math:`\alpha = 0` does not move, so its step touches nothing
(``t = 0`` is excluded and its start is where it already is), and two such robots keep
their distance :math:`|x_j - x_i|`, which is not below :math:`\min(s, |x_j - x_i|)`. A
conflict needs the distance to shrink, :math:`(\alpha_j d_j - \alpha_i d_i) \cdot
(x_j - x_i) < 0`, so :math:`\alpha_j d_j \cdot (x_j - x_i) < 0` or
:math:`\alpha_i d_i \cdot (x_j - x_i) > 0`: every conflicting pair has a robot at fault,
and it moves (:math:`\alpha > 0`); a blocked step moves too. A stopped robot *can* still
be hit by one that moves (that robot is then at fault, and found like any other); so each
pass of step 2 that finds anything sets at least one more :math:`\alpha` to 0, the number
of moving robots strictly decreases, and step 2 ends after at most (number of moving robots
+ 1) passes, with nothing left to find. The rounds look at the candidate pairs only, which
loses nothing: every pair that conflicts at *some* fractions is a candidate (next
paragraph), and the fractions a round sees are some fractions.

Cost: the pairs that can conflict at all are found once per call, for *any* fractions:
with fractions :math:`\alpha_i, \alpha_j` the relative position at time ``t`` is
:math:`x_j - x_i + a d_j - b d_i` with :math:`a = t\alpha_j, b = t\alpha_i \in [0, 1]`, so
a pair can only conflict if that parallelogram comes within :math:`\min(s, |x_j - x_i|)`
of the origin (every point of it is reached by some fractions, so no smaller set is
valid for all rounds). The pairs are drawn from one :class:`scipy.spatial.cKDTree` of the
step midpoints (radius :math:`s + \max_i |d_i|`), cut by the parallelogram's two
edge-normal strips, then by its exact distance (up to ``FILTER_MIN_PAIRS`` tree pairs are
kept as they are: a superset, cheaper than cutting when there are few). A round then
re-evaluates only the pairs with a robot whose :math:`\alpha` changed (a pair's conflict
depends on its own two steps only), and re-tests only the still-blocked steps. Nothing is
N x N: at a fixed density (robots per km²) the work per robot is constant; a denser crowd
with the same :math:`v\Delta t` has proportionally more robots within one step of each
other, and so proportionally more pairs per robot (``benchmarks/safety.py``).

Symbols
-------
=====================================  ==================================================
text                                   code
=====================================  ==================================================
:math:`r` (body radius, km)            ``SafetyParams.radius`` (YAML ``robots.radius``)
:math:`\alpha_i`                       ``SafeStep.fractions``
:math:`d_i`                            ``proposed - positions``
=====================================  ==================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from adoc_cvx.control.params import _as_positions
from adoc_cvx.params import Checks, option
from adoc_cvx.world import OccupancyGrid

__all__ = ["SafetyParams", "SafeStep", "enforce_safety", "conflicting_pairs"]

#: Relative margin on 2r for accepted steps (see the module notes).
SEPARATION_MARGIN = 1e-9

#: Raw k-d tree pairs above which they are cut down to the exact candidates; below it they are
#: all kept (a superset: the same fractions, a few more pairs evaluated per round), as the
#: cuts' fixed cost of some 60 numpy calls would outweigh what they save (N = 500: ~0.3 pairs
#: per robot).
FILTER_MIN_PAIRS = 2048


@dataclass(frozen=True)
class SafetyParams:
    """Robot bodies and the safety layer (:func:`enforce_safety`).

    Parameters
    ----------
    radius : float
        Body radius :math:`r` (km), >= 0: no two robots are ever closer than ``2 * radius``.
        0 means point robots (only the obstacle part of the layer acts). The default 0.01 km
        (10 m) is the paper scenario's; the scale benchmarks use 0.01 sqrt(500 / N).
    max_halvings : int
        Rounds that halve the step fractions before the remaining conflicts stop their
        robots, >= 0 (not a YAML key).
    """

    radius: float = 0.01
    max_halvings: int = option(4, internal=True)

    def __post_init__(self) -> None:
        check = Checks(self)
        check.number("radius", rule="must be >= 0 (0: point robots)", test=lambda v: v >= 0)
        check.integer("max_halvings", rule="must be >= 0", test=lambda v: v >= 0)
        check.done()

    @property
    def separation(self) -> float:
        """The smallest allowed distance between two robots, ``2 * radius`` (km)."""
        return 2.0 * self.radius


@dataclass(frozen=True)
class SafeStep:
    """Result of :func:`enforce_safety`.

    Attributes
    ----------
    new_positions : ndarray, shape (N, 2)
        ``positions + fractions[:, None] * (proposed - positions)``.
    fractions : ndarray, shape (N,)
        Step fractions :math:`\\alpha_i` in [0, 1] (1 for robots that were not proposed to
        move).
    slowed : ndarray of bool, shape (N,)
        Robots proposed to move whose step was shortened (``fractions < 1``).
    stopped : ndarray of bool, shape (N,)
        Robots proposed to move that were stopped (``fractions == 0``).
    rounds : int
        Passes made (halving rounds plus stopping passes).
    """

    new_positions: np.ndarray
    fractions: np.ndarray
    slowed: np.ndarray
    stopped: np.ndarray
    rounds: int

    @property
    def slowed_fraction(self) -> float:
        """Fraction of all robots that were slowed (0 for an empty swarm)."""
        return float(self.slowed.mean()) if self.slowed.size else 0.0


class _Pairs(NamedTuple):
    """Candidate pairs (i < j) that conflict for some step fractions (:func:`_candidate_pairs`)."""

    i: np.ndarray
    j: np.ndarray
    offset: np.ndarray  # x_j - x_i at the start, (P, 2)
    limit_sq: np.ndarray  # min(s, |x_j - x_i|)^2, (P,)

    def take(self, index: np.ndarray) -> _Pairs:
        """The pairs at ``index``."""
        offset = np.take(self.offset, index, axis=0)
        return _Pairs(self.i[index], self.j[index], offset, self.limit_sq[index])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise 2-D cross product ``a_x b_y - a_y b_x``, shape (P,)."""
    return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product, shape (P,)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]


def _origin_to_edge_sq(start: np.ndarray, edge: np.ndarray) -> np.ndarray:
    """Squared distance from the origin to the segments ``start + tau * edge``, tau in [0, 1]."""
    edge_sq = _dot(edge, edge)
    tau = np.divide(-_dot(start, edge), edge_sq, out=np.zeros_like(edge_sq), where=edge_sq > 0)
    closest = start + np.minimum(np.maximum(tau, 0.0), 1.0)[:, None] * edge
    return _dot(closest, closest)


def _parallelogram_gap_sq(offset: np.ndarray, step_i: np.ndarray, step_j: np.ndarray) -> np.ndarray:
    """Squared distance from the origin to the parallelogram ``offset + a step_j - b step_i``,
    ``a, b`` in [0, 1]: the smallest relative position the pair can take at any fractions."""
    neg_i = -step_i
    gap_sq = np.minimum(
        np.minimum(_origin_to_edge_sq(offset, step_j), _origin_to_edge_sq(offset + neg_i, step_j)),
        np.minimum(_origin_to_edge_sq(offset, neg_i), _origin_to_edge_sq(offset + step_j, neg_i)),
    )
    det = _cross(step_j, neg_i)  # offset + a step_j + b neg_i = 0, by Cramer's rule
    regular = det != 0
    a = np.divide(_cross(neg_i, offset), det, out=np.full_like(det, -1.0), where=regular)
    b = np.divide(_cross(offset, step_j), det, out=np.full_like(det, -1.0), where=regular)
    inside = (a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)
    return np.where(inside, 0.0, gap_sq)


def _strip_admits(
    ends_i: np.ndarray, normals_j: np.ndarray, index_i: np.ndarray, index_j: np.ndarray, reach
) -> np.ndarray:
    """Whether the pairs' parallelograms ``x_j - x_i + a d_j - b d_i`` (a, b in [0, 1]) come
    within ``reach`` of the origin along ``n_j``, the unit normal of ``d_j`` (0 for a robot
    that does not move): a necessary condition for coming within ``reach`` at all. The
    projections run from ``c_j - x_i . n_j`` to ``c_j - (x_i + d_i) . n_j``, ``c_j = x_j .
    n_j``; ``ends_i`` rows are ``(x_i, x_i + d_i)``, ``normals_j`` rows ``(n_j, c_j)``."""
    ends = np.take(ends_i, index_i, axis=0)
    normal = np.take(normals_j, index_j, axis=0)
    near = normal[:, 2] - _dot(ends[:, :2], normal)
    far = normal[:, 2] - _dot(ends[:, 2:], normal)
    return (np.minimum(near, far) < reach) & (np.maximum(near, far) > -reach)


def _candidate_pairs(
    p: np.ndarray, d: np.ndarray, separation: float, filter_min_pairs: int | None = None
) -> _Pairs:
    """Every pair that can conflict for SOME fractions: with fractions alpha_i, alpha_j the
    relative position at time t is ``offset + a d_j - b d_i`` with ``a = t alpha_j`` and
    ``b = t alpha_i`` in [0, 1], so a conflict needs the parallelogram of those points to
    come within ``min(s, |offset|)`` of the origin (and any point of it is reached by some
    fractions). Found among the pairs whose step midpoints are within ``s + max |d|`` (a
    k-d tree), cut by the parallelogram's two edge-normal strips (cheap), then kept by the
    exact distance; every test has the slack ``1e-9 (s + 2 max |d| + max |x|)`` (it may only
    keep too many). Up to ``filter_min_pairs`` (default :data:`FILTER_MIN_PAIRS`) raw pairs
    are all kept instead."""
    empty = np.zeros(0, dtype=np.intp)
    if separation <= 0 or p.shape[0] < 2:
        return _Pairs(empty, empty, np.zeros((0, 2)), np.zeros(0))
    length = np.sqrt(_dot(d, d))
    longest = float(length.max())
    ends = np.concatenate((p, p + d), axis=1)
    slack = SEPARATION_MARGIN * (separation + 2.0 * longest + float(np.abs(ends).max()))
    reach = separation + slack
    tree = cKDTree(p + 0.5 * d, balanced_tree=False)
    pairs = tree.query_pairs(separation + longest, output_type="ndarray")
    i, j = (pairs[:, 0], pairs[:, 1]) if pairs.size else (empty, empty)
    if i.size <= (FILTER_MIN_PAIRS if filter_min_pairs is None else filter_min_pairs):
        offset = np.take(p, j, axis=0) - np.take(p, i, axis=0)
        return _Pairs(i, j, offset, np.minimum(separation**2, _dot(offset, offset)))
    with np.errstate(divide="ignore", invalid="ignore"):
        normal = np.where(length[:, None] > 0, d[:, ::-1] * [-1.0, 1.0] / length[:, None], 0.0)
    normals = np.column_stack([normal, _dot(p, normal)])
    keep = np.flatnonzero(_strip_admits(ends, normals, i, j, reach))
    i, j = i[keep], j[keep]
    keep = np.flatnonzero(_strip_admits(ends, normals, j, i, reach))
    i, j = i[keep], j[keep]
    start_end_i, start_end_j = np.take(ends, i, axis=0), np.take(ends, j, axis=0)
    offset = start_end_j[:, :2] - start_end_i[:, :2]
    step_i = start_end_i[:, 2:] - start_end_i[:, :2]
    step_j = start_end_j[:, 2:] - start_end_j[:, :2]
    limit_sq = np.minimum(separation**2, _dot(offset, offset))
    gap = np.sqrt(_parallelogram_gap_sq(offset, step_i, step_j))
    keep = np.flatnonzero(gap < np.sqrt(limit_sq) + slack)
    return _Pairs(i[keep], j[keep], np.take(offset, keep, axis=0), limit_sq[keep])


def _conflicts(pairs: _Pairs, steps: np.ndarray) -> np.ndarray:
    """Which candidate pairs come closer than their limit while moving by ``steps`` (the
    closest approach of two straight, simultaneous, constant-speed motions)."""
    if pairs.i.size == 0:
        return np.zeros(0, dtype=bool)
    rel = np.take(steps, pairs.j, axis=0) - np.take(steps, pairs.i, axis=0)
    rel_sq = _dot(rel, rel)
    along = _dot(pairs.offset, rel)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(rel_sq > 0, np.minimum(np.maximum(-along / rel_sq, 0.0), 1.0), 0.0)
    closest = pairs.offset + t[:, None] * rel
    return _dot(closest, closest) < pairs.limit_sq


class _Rounds:
    """The conflict state of the candidate pairs under the current fractions, kept up to date
    incrementally: a pair's conflict depends only on its two robots' steps, so after the
    fractions of some robots change only the pairs touching them are evaluated again."""

    def __init__(self, pairs: _Pairs, d: np.ndarray, alpha: np.ndarray) -> None:
        self.pairs, self.d, self.alpha = pairs, d, alpha
        self.bad = _conflicts(pairs, alpha[:, None] * d)

    def update(self, changed: np.ndarray) -> None:
        """Re-evaluate the pairs with a robot in the boolean mask ``changed``."""
        touched = np.flatnonzero(changed[self.pairs.i] | changed[self.pairs.j])
        if touched.size:
            steps = self.alpha[:, None] * self.d
            self.bad[touched] = _conflicts(self.pairs.take(touched), steps)

    def involved(self, blocked: np.ndarray) -> np.ndarray:
        """Robots with a blocked step or at fault in a conflicting pair: moving toward the
        other robot (``step_i . (x_j - x_i) > 0``). A conflict needs ``(step_j - step_i) .
        (x_j - x_i) < 0``, so at least one robot of the pair is at fault, and it moves."""
        involved = blocked.copy()
        bad = self.pairs.take(np.flatnonzero(self.bad))
        step_i = self.alpha[bad.i, None] * self.d[bad.i]
        step_j = self.alpha[bad.j, None] * self.d[bad.j]
        involved[bad.i[_dot(step_i, bad.offset) > 0]] = True
        involved[bad.j[_dot(step_j, bad.offset) < 0]] = True
        return involved


def enforce_safety(
    positions: ArrayLike,
    proposed: ArrayLike,
    obstacle_map: OccupancyGrid,
    params: SafetyParams | None = None,
) -> SafeStep:
    """Shorten the proposed steps until no two bodies meet and no step touches a known
    obstacle (module notes: the rounds and the proof).

    Parameters
    ----------
    positions : array_like, shape (N, 2)
        Current positions (km), assumed separated by at least ``2 * radius`` (the layer
        never lets a pair that is closer come any closer).
    proposed : array_like, shape (N, 2)
        The positions the control law proposes.
    obstacle_map : OccupancyGrid
        The known map :math:`m_k`.
    params : SafetyParams, optional

    Returns
    -------
    SafeStep
    """
    params = SafetyParams() if params is None else params
    p = _as_positions(positions)
    d = _as_positions(proposed, "proposed") - p
    if d.shape != p.shape:
        raise ValueError(f"proposed has shape {d.shape}, positions {p.shape}")
    n = p.shape[0]
    moving = np.any(d != 0, axis=1)
    alpha = np.ones(n)
    pairs = _candidate_pairs(p, d, params.separation * (1.0 + SEPARATION_MARGIN))
    state = _Rounds(pairs, d, alpha)
    blocked = obstacle_map.segments_touch_occupied(p, d) if n else np.zeros(0, bool)
    rounds = 0
    for _ in range(params.max_halvings):
        involved = state.involved(blocked)
        if not involved.any():
            break
        rounds += 1
        alpha[involved] *= 0.5
        state.update(involved)
        recheck = np.flatnonzero(blocked)  # shortened steps inside a free one stay free
        blocked[recheck] = obstacle_map.segments_touch_occupied(
            p[recheck], alpha[recheck, None] * d[recheck]
        )
    for _ in range(int(moving.sum()) + 1):  # each pass stops at least one more robot
        involved = state.involved(blocked)
        if not involved.any():
            break
        rounds += 1
        alpha[involved] = 0.0
        state.update(involved)
        blocked[involved] = False  # a robot that does not move touches nothing
    else:  # pragma: no cover - excluded by the proof in the module notes
        raise RuntimeError("the safety layer did not converge")
    new_positions = p + alpha[:, None] * d
    slowed = moving & (alpha < 1)
    return SafeStep(new_positions, alpha, slowed, moving & (alpha == 0), rounds)


def conflicting_pairs(
    positions: ArrayLike, new_positions: ArrayLike, separation: float
) -> np.ndarray:
    """Pairs ``(i, j)``, ``i < j``, that come closer than ``min(separation, start distance)``
    at some time while moving in straight lines from ``positions`` to ``new_positions``.

    The check :func:`enforce_safety` makes its result pass, for tests and diagnostics.

    Returns
    -------
    ndarray of int, shape (P, 2)
    """
    p = _as_positions(positions)
    d = _as_positions(new_positions, "new_positions") - p
    pairs = _candidate_pairs(p, d, float(separation))
    bad = _conflicts(pairs, d)
    return np.column_stack([pairs.i[bad], pairs.j[bad]])
