"""The safety layer (adoc_cvx.control.safety): bodies never overlap and no step touches a known
obstacle, whatever the proposed steps; the separated initial sampling; the exact swept test;
the phi >= 2r rule. Every check here is brute force (N x N pairs, dense sampling), independent
of the layer's k-d tree and candidate cells."""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest
from _scenarios import diag_cov, free_scenario
from hypothesis import given, settings
from hypothesis import strategies as st

from adoc_cvx.api import simulate
from adoc_cvx.config import load_config
from adoc_cvx.control import SafetyParams, conflicting_pairs, enforce_safety
from adoc_cvx.control import safety as safety_module
from adoc_cvx.control.safety import SEPARATION_MARGIN, _candidate_pairs
from adoc_cvx.exceptions import ConfigError
from adoc_cvx.ot import GMM
from adoc_cvx.sim import sample_initial_positions
from adoc_cvx.world import OccupancyGrid

FREE = OccupancyGrid(np.zeros((40, 40), dtype=bool), 0.05)  # 2 x 2 km, no obstacle


def closest_approach_brute_force(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """N x N matrix of min_t |x_j(t) - x_i(t)| for straight simultaneous motions p -> q
    (the quadratic's minimum, clipped to [0, 1]), the diagonal set to inf."""
    off = p[None, :, :] - p[:, None, :]
    rel = (q - p)[None, :, :] - (q - p)[:, None, :]
    a = (rel**2).sum(axis=2)
    b = (off * rel).sum(axis=2)
    t = np.clip(np.divide(-b, a, out=np.zeros_like(a), where=a > 0), 0.0, 1.0)
    dist = np.linalg.norm(off + t[..., None] * rel, axis=2)
    np.fill_diagonal(dist, np.inf)
    return dist


def separated_swarm(rng: np.random.Generator, n: int, box: float, radius: float) -> np.ndarray:
    """Up to ``n`` points in [0.5, 0.5 + box]^2, no two closer than 2r (greedy thinning)."""
    pts = 0.5 + rng.uniform(0, box, (n, 2))
    keep: list[int] = []
    for i in range(n):
        if all(np.linalg.norm(pts[i] - pts[j]) > 2 * radius for j in keep):
            keep.append(i)
    return pts[keep]


def assert_safe(p: np.ndarray, q: np.ndarray, radius: float) -> None:
    assert closest_approach_brute_force(p, q).min(initial=np.inf) >= 2 * radius


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 60),
    box=st.floats(0.05, 0.6),
    radius=st.floats(0.002, 0.03),
    step=st.floats(0.001, 0.2),
    kind=st.sampled_from(["random", "swap", "one_point", "head_on"]),
)
def test_no_pair_ever_comes_closer_than_two_radii(seed, n, box, radius, step, kind) -> None:
    rng = np.random.default_rng(seed)
    p = separated_swarm(rng, n, box, radius)
    if kind == "random":
        q = p + rng.normal(0, step, p.shape)
    elif kind == "swap":  # every robot proposes the position of another one
        q = p[rng.permutation(p.shape[0])]
    elif kind == "one_point":  # all aimed at one point
        q = np.broadcast_to(p.mean(axis=0), p.shape).copy()
    else:  # robots 2k and 2k + 1 head-on at each other, by ``step`` (through, if long)
        partner = np.minimum(np.arange(p.shape[0]) ^ 1, p.shape[0] - 1)
        toward = p[partner] - p
        norm = np.linalg.norm(toward, axis=1, keepdims=True)
        q = p + step * np.divide(toward, norm, out=np.zeros_like(toward), where=norm > 0)
    params = SafetyParams(radius=radius)
    out = enforce_safety(p, q, FREE, params)
    assert_safe(p, out.new_positions, radius)
    assert conflicting_pairs(p, out.new_positions, 2 * radius).shape == (0, 2)
    # only shortened: the same direction, a fraction in [0, 1] of the proposed step
    assert np.all((out.fractions >= 0) & (out.fractions <= 1))
    np.testing.assert_allclose(out.new_positions, p + out.fractions[:, None] * (q - p))


def conflicts_brute_force(p: np.ndarray, steps: np.ndarray, limit: float) -> np.ndarray:
    """N x N: pairs whose closest approach while moving by ``steps`` is below
    ``min(limit, start distance)`` (the layer's conflict, computed over all pairs)."""
    start = closest_approach_brute_force(p, p)
    return closest_approach_brute_force(p, p + steps) < np.minimum(limit, start)


def reference_fractions(p: np.ndarray, q: np.ndarray, params: SafetyParams) -> np.ndarray:
    """The layer's rounds on an obstacle-free map, every pair re-evaluated from scratch every
    round (N x N): what the incremental version must reproduce."""
    d = q - p
    limit = params.separation * (1 + SEPARATION_MARGIN)
    off = p[None, :, :] - p[:, None, :]  # off[i, j] = x_j - x_i
    alpha = np.ones(p.shape[0])

    def involved() -> np.ndarray:
        steps = alpha[:, None] * d
        bad = conflicts_brute_force(p, steps, limit)
        fault = bad & ((off * steps[:, None, :]).sum(axis=2) > 0)  # i moves toward j
        return fault.any(axis=1)

    for _ in range(params.max_halvings):
        hit = involved()
        if not hit.any():
            break
        alpha[hit] *= 0.5
    while (hit := involved()).any():
        alpha[hit] = 0.0
    return alpha


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 50),
    box=st.floats(0.05, 0.4),
    radius=st.floats(0.002, 0.02),
    step=st.floats(0.001, 0.1),
    filtered=st.booleans(),
)
def test_incremental_rounds_match_a_full_re_evaluation(seed, n, box, radius, step, filtered):
    rng = np.random.default_rng(seed)
    p = separated_swarm(rng, n, box, radius)
    q = p + rng.normal(0, step, p.shape)
    params = SafetyParams(radius=radius)
    # filtered: the raw tree pairs cut to the exact candidates even for a few robots
    with mock.patch.object(safety_module, "FILTER_MIN_PAIRS", 0 if filtered else 10**9):
        out = enforce_safety(p, q, FREE, params)
    expected = reference_fractions(p, q, params)
    np.testing.assert_array_equal(out.fractions, expected)
    assert_safe(p, out.new_positions, radius)


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 60),
    box=st.floats(0.02, 0.5),
    radius=st.floats(0.001, 0.03),
    step=st.floats(0.001, 0.3),
    kind=st.sampled_from(["random", "parallel", "still", "one_point"]),
)
def test_candidate_pairs_never_drop_a_conflict_at_any_fractions(
    seed, n, box, radius, step, kind
) -> None:
    rng = np.random.default_rng(seed)
    p = separated_swarm(rng, n, box, radius)
    if kind == "random":
        d = rng.normal(0, step, p.shape)
    elif kind == "parallel":  # a flow, slightly perturbed: long steps, small relative motion
        d = np.array([step, 0.3 * step]) + rng.normal(0, 0.05 * step, p.shape)
    elif kind == "still":  # some robots do not move
        d = rng.normal(0, step, p.shape) * (rng.random((p.shape[0], 1)) < 0.5)
    else:
        d = p.mean(axis=0) - p
    limit = 2 * radius * (1 + SEPARATION_MARGIN)
    raw = _candidate_pairs(p, d, limit, filter_min_pairs=10**9)  # all the k-d tree's pairs
    pairs = _candidate_pairs(p, d, limit, filter_min_pairs=0)  # cut to the exact ones
    assert pairs.i.size <= raw.i.size
    for found in (raw, pairs):
        candidate = np.zeros((p.shape[0], p.shape[0]), dtype=bool)
        candidate[found.i, found.j] = candidate[found.j, found.i] = True
        for _ in range(12):  # random fractions, with zeros, halvings and ones among them
            alpha = rng.choice([0.0, 0.125, 0.25, 0.5, 1.0, rng.random()], p.shape[0])
            bad = conflicts_brute_force(p, alpha[:, None] * d, limit)
            assert not (bad & ~candidate).any()
    # and the set is tight: each candidate comes within its limit for some fractions (the
    # relative positions offset + a d_j - b d_i on a fine grid of a, b in [0, 1])
    grid = np.linspace(0.0, 1.0, 201)
    off = p[pairs.j] - p[pairs.i]
    rel = off[:, None, None, :] + grid[None, :, None, None] * d[pairs.j][:, None, None, :]
    rel = rel - grid[None, None, :, None] * d[pairs.i][:, None, None, :]
    nearest = np.linalg.norm(rel, axis=3).min(axis=(1, 2))
    cell = np.linalg.norm(d[pairs.i], axis=1) + np.linalg.norm(d[pairs.j], axis=1)
    assert np.all(nearest <= np.sqrt(pairs.limit_sq) + cell / 200 + 1e-12)


def test_two_robots_swapping_do_not_pass_through_each_other() -> None:
    p = np.array([[1.0, 1.0], [1.04, 1.0]])
    out = enforce_safety(p, p[::-1], FREE, SafetyParams(radius=0.01))
    # the endpoints alone would be 0.04 apart: the layer must see the crossing in between
    assert closest_approach_brute_force(p, p[::-1]).min() == 0.0
    assert_safe(p, out.new_positions, 0.01)
    assert out.slowed.all()


def test_head_on_pair_closes_in_to_just_above_the_separation() -> None:
    p = np.array([[1.0, 1.0], [1.06, 1.0]])
    q = p + [[0.05, 0.0], [-0.05, 0.0]]
    out = enforce_safety(p, q, FREE, SafetyParams(radius=0.01))
    gap = np.linalg.norm(out.new_positions[1] - out.new_positions[0])
    assert 0.02 <= gap < 0.06  # both moved (halved twice), and stayed apart
    np.testing.assert_allclose(out.fractions, [0.25, 0.25])


def test_unhindered_robots_keep_their_full_step() -> None:
    rng = np.random.default_rng(3)
    p = np.column_stack([np.linspace(0.2, 1.8, 30), np.full(30, 1.0)])  # 55 m apart
    q = p + rng.normal(0, 0.005, p.shape)
    out = enforce_safety(p, q, FREE, SafetyParams(radius=0.01))
    np.testing.assert_array_equal(out.new_positions, q)
    assert not out.slowed.any() and out.slowed_fraction == 0.0


def test_a_stopped_robot_is_not_hit_by_the_ones_behind_it() -> None:
    # a queue heading right into a wall: the leader is stopped by the wall (it stands 0.1 mm
    # from it), and each robot behind would end inside the next one if it kept its step
    occ = np.zeros((40, 40), dtype=bool)
    occ[:, 30:] = True  # wall from x = 1.5 km
    grid = OccupancyGrid(occ, 0.05)
    x = 1.5 - 1e-4 - 0.025 * np.arange(6)
    p = np.column_stack([x, np.full(6, 1.0)])
    out = enforce_safety(p, p + [0.05, 0.0], grid, SafetyParams(radius=0.01))
    assert out.stopped[0]
    assert_safe(p, out.new_positions, 0.01)
    assert not grid.segments_touch_occupied(p, out.new_positions - p).any()
    assert out.rounds > SafetyParams().max_halvings  # the stopping passes were needed


def test_radius_zero_is_point_robots_with_only_the_obstacle_check() -> None:
    p = np.array([[1.0, 1.0], [1.001, 1.0]])
    out = enforce_safety(p, p[::-1], FREE, SafetyParams(radius=0.0))
    np.testing.assert_array_equal(out.new_positions, p[::-1])


# ---------------------------------------------------------------------------------------------
# obstacles: the exact swept test
# ---------------------------------------------------------------------------------------------


def corner_grid() -> OccupancyGrid:
    occ = np.zeros((20, 20), dtype=bool)
    occ[10:, 10:] = True  # occupied square [0.5, 1] x [0.5, 1], corner at (0.5, 0.5)
    return OccupancyGrid(occ, 0.05)


def test_a_step_cutting_a_corner_by_a_hair_is_refused() -> None:
    grid = corner_grid()
    # from below-right of the corner to above-left, clipping the corner cell for
    # 0.4 % of the step (0 <= x - 0.5 <= 1e-4 km), between the sampled points t = 1/3, 2/3
    p = np.array([[0.512, 0.4881]])
    d = np.array([[-0.03, 0.03]])
    # the sampled primitive misses it, the exact one does not
    assert not grid.segments_blocked(p, d).any()
    assert grid.segments_touch_occupied(p, d).all()
    out = enforce_safety(p, p + d, grid, SafetyParams(radius=0.01))
    assert out.slowed[0]
    assert not grid.segments_touch_occupied(p, out.new_positions - p).any()
    # passing 0.1 mm outside the corner is allowed in full
    d_out = np.array([[-0.03, 0.03]])
    assert not grid.segments_touch_occupied(p - [[0.0, 2e-4]], d_out).any()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(0.01, 0.4))
def test_swept_test_matches_dense_sampling(seed, scale) -> None:
    rng = np.random.default_rng(seed)
    occ = rng.random((12, 15)) < 0.15
    grid = OccupancyGrid(occ, 0.1, (0.3, -0.2))
    n = 25
    p = np.column_stack([rng.uniform(0.3, 1.8, n), rng.uniform(-0.2, 1.0, n)])
    d = rng.normal(0, scale, (n, 2))
    d[::5, 0] = 0.0  # axis-parallel steps
    got = grid.segments_touch_occupied(p, d)
    t = np.linspace(1e-6, 1.0, 20001)
    rows, cols, _ = grid.cell_index(p)
    x0, y0 = grid.origin
    occ_rows, occ_cols = np.nonzero(occ)
    for i in range(n):
        end = p[i] + d[i]
        outside = not (0.3 <= end[0] < 1.8 and -0.2 <= end[1] < 1.0)
        pts = p[i] + t[:, None] * d[i]
        hit = outside
        for r, c in zip(occ_rows, occ_cols, strict=True):
            if occ[rows[i], cols[i]] and (r, c) == (rows[i], cols[i]):
                continue  # the occupied start cell may be left
            lo = (x0 + c * 0.1, y0 + r * 0.1)
            inside = (pts[:, 0] >= lo[0]) & (pts[:, 0] <= lo[0] + 0.1)
            inside &= (pts[:, 1] >= lo[1]) & (pts[:, 1] <= lo[1] + 0.1)
            hit = hit or bool(inside.any())
        if abs(float(got[i]) - float(hit)) > 0:
            # sampling at 20001 points can only miss a touch shorter than 5e-5 of the step
            assert got[i] and not hit, (i, p[i], d[i])


def test_a_robot_inside_a_newly_occupied_cell_may_leave_but_not_cross_another() -> None:
    occ = np.zeros((20, 20), dtype=bool)
    occ[10, 10] = occ[10, 12] = True
    grid = OccupancyGrid(occ, 0.05)
    p = np.array([[0.525, 0.525], [0.525, 0.525]])
    d = np.array([[-0.04, 0.0], [0.08, 0.0]])  # out to the free left; through cell (10, 12)
    np.testing.assert_array_equal(grid.segments_touch_occupied(p, d), [False, True])


# ---------------------------------------------------------------------------------------------
# separated initial sampling, configuration
# ---------------------------------------------------------------------------------------------


def test_initial_sampling_separates_the_robots() -> None:
    gmm = GMM([1.0], [[1.0, 1.0]], [diag_cov(0.04)])  # sigma 0.2 km: ~50 pairs within 2r
    rng = np.random.default_rng(0)
    unseparated = gmm.sample(200, np.random.default_rng(0))
    gap = closest_approach_brute_force(unseparated, unseparated).min()
    assert gap < 0.02  # the plain draw has pairs closer than 2r: the test can fail
    p = sample_initial_positions(gmm, 200, FREE, rng, radius=0.01)
    assert p.shape == (200, 2)
    assert closest_approach_brute_force(p, p).min() > 0.02


def test_a_gmm_too_narrow_for_the_bodies_is_a_config_error() -> None:
    gmm = GMM([1.0], [[1.0, 1.0]], [diag_cov(1e-5)])  # sigma 3 m for 100 bodies of 10 m
    with pytest.raises(ConfigError, match=r"robots\.radius = 0\.01.*robots\.count = 100"):
        sample_initial_positions(gmm, 100, FREE, np.random.default_rng(0), radius=0.01)


def test_rho_robot_below_two_radii_names_both_keys() -> None:
    data = free_scenario(control={"rho_robot": 0.05})
    data["robots"]["radius"] = 0.03
    with pytest.raises(ConfigError) as info:
        load_config(data)
    assert "control.rho_robot" in str(info.value) and "robots.radius" in str(info.value)
    data["robots"]["radius"] = 0.025  # 2r = rho_robot is allowed
    assert load_config(data).robots.radius == 0.025


# ---------------------------------------------------------------------------------------------
# the simulator: every method, a known corner, bodies
# ---------------------------------------------------------------------------------------------


def corner_scenario(method: str) -> dict:
    """Start lower left, goal upper right, a known block whose corner the straight line
    passes: the shortest way cuts diagonally past the corner."""
    block = {"rect": [2.5, 0.0, 3.5, 2.0]}
    data = free_scenario(
        obstacles={"truth": [block], "prior": [block]},
        mapping={"kind": "grid", "resolution": 0.1},
        initial={"weights": [1.0], "means": [[1.2, 1.0]], "covariances": [diag_cov(0.05)]},
        goal={"weights": [1.0], "means": [[4.8, 3.0]], "covariances": [diag_cov(0.1)]},
    )
    data["robots"] = {"count": 40, "speed": 5.0, "radius": 0.02}
    data["time"]["max_steps"] = 120
    data["planner"]["method"] = method
    return data


@pytest.mark.parametrize("method", ["adoc", "pdf-apf", "sapf", "spp"])
def test_no_method_cuts_a_known_corner_or_lets_bodies_overlap(method: str) -> None:
    result = simulate(load_config(corner_scenario(method)))
    m = result.metrics
    assert m["swept_collisions"] == 0 and m["obstacle_collisions"] == 0
    assert m["separation_violations"] == 0
    assert m["min_separation_km"] >= 0.04
    steps = np.linalg.norm(np.diff(result.positions, axis=0), axis=2)
    assert steps.max() <= 0.05 * (1 + 1e-9)  # robots only slow down: speed <= v
    moved = np.linalg.norm(result.positions[-1] - result.positions[0], axis=1)
    # the swarm went somewhere, some robots past the corner: the checks are not vacuous
    assert np.median(moved) > 0.25 and (result.positions[-1, :, 0] > 3.5).any()
    assert 0.0 <= m["robots_slowed_fraction"] <= 1.0
