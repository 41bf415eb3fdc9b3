"""Tests for adoc_cvx.mapping: Gaussian-obstacle inner products against closed forms and
quadrature; Hilbert and grid mappers against the truth, the prior and their contracts."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest
from scipy import ndimage
from scipy.special import expit, ndtr

from adoc_cvx.mapping import MAPPER_OPTIONS, GridMapper, HilbertMapper, MapUpdate, make_mapper
from adoc_cvx.world import (
    Circle,
    ObstacleField,
    OccupancyGrid,
    Rect,
    Region,
    obstacle_mass,
    rasterize,
    sensed_mask,
    smoothed_obstacle_field,
)
from adoc_cvx.world import gaussian_mass as mapping


def bilinear_tolerance(cov: np.ndarray, res: float) -> float:
    """Bound on the bilinear interpolation error of the smoothed field: (h^2 / 8) times
    the L1 norm of the Gaussian's second derivatives, 4 phi(1) / s^2 per axis, where s^2 is
    the conditional variance along that axis."""
    prec = np.linalg.inv(cov)
    return res**2 / 8 * 4 * 0.2419707 * (prec[0, 0] + prec[1, 1]) + 1e-6


def quadrature_mass(grid: OccupancyGrid, means: np.ndarray, cov: np.ndarray, sub: int = 8):
    """Midpoint rule with sub x sub points in every occupied cell."""
    occ_r, occ_c = np.nonzero(grid.occupied)
    h = grid.resolution
    off = (np.arange(sub) + 0.5) / sub * h
    px = (grid.origin[0] + occ_c[:, None] * h + off[None, :])[:, None, :]
    py = (grid.origin[1] + occ_r[:, None] * h + off[None, :])[:, :, None]
    px, py = np.broadcast_arrays(px, py)
    px, py = px.ravel(), py.ravel()
    prec = np.linalg.inv(cov)
    norm = (h / sub) ** 2 / (2 * math.pi * math.sqrt(np.linalg.det(cov)))
    out = []
    for mx, my in means:
        dx, dy = px - mx, py - my
        q = prec[0, 0] * dx * dx + 2 * prec[0, 1] * dx * dy + prec[1, 1] * dy * dy
        out.append(norm * np.exp(-0.5 * q).sum())
    return np.array(out)


# --------------------------------------------------------------------------------------
# obstacle_mass
# --------------------------------------------------------------------------------------

TALL = Region(10.0, 40.0)


@pytest.mark.parametrize(
    "cov", [np.diag([0.5, 0.5]), np.array([[0.4, 0.25], [0.25, 0.6]]), np.diag([0.08, 0.3])]
)
def test_half_plane_mass_is_normal_cdf(cov: np.ndarray) -> None:
    # m = 1 for x >= 5 (a cell edge); beyond x = 10 (outside W) counts as free. Means sit
    # near y = 20 of a 40 km tall region, so the y truncation is negligible.
    grid = rasterize([Rect(5.0, 0.0, 10.0, 40.0)], TALL, 0.05)
    rng = np.random.default_rng(0)
    means = np.column_stack([rng.uniform(2.0, 11.0, 300), rng.uniform(18.0, 22.0, 300)])
    sx = math.sqrt(cov[0, 0])
    expected = ndtr((10.0 - means[:, 0]) / sx) - ndtr((5.0 - means[:, 0]) / sx)
    fast = obstacle_mass(grid, means, cov)
    np.testing.assert_allclose(fast, expected, atol=bilinear_tolerance(cov, 0.05))
    exact = mapping._exact_mass(grid, means, np.broadcast_to(cov, (300, 2, 2)))
    np.testing.assert_allclose(exact, expected, atol=2e-6)


def test_rectangle_mass_with_diagonal_covariance_is_erf_product() -> None:
    region = Region(12.0, 10.0)
    rect = Rect(3.0, 2.5, 7.5, 6.0)  # on cell edges of the 0.05 km grid
    grid = rasterize([rect], region, 0.05)
    rng = np.random.default_rng(1)
    means = rng.uniform([0.0, 0.0], [12.0, 10.0], size=(400, 2))
    covs = np.array([np.diag(rng.uniform(0.05, 0.8, 2)) for _ in range(400)])
    sx, sy = np.sqrt(covs[:, 0, 0]), np.sqrt(covs[:, 1, 1])
    expected = (ndtr((7.5 - means[:, 0]) / sx) - ndtr((3.0 - means[:, 0]) / sx)) * (
        ndtr((6.0 - means[:, 1]) / sy) - ndtr((2.5 - means[:, 1]) / sy)
    )
    # All distinct covariances: the exact path.
    np.testing.assert_allclose(obstacle_mass(grid, means, covs), expected, atol=1e-6)
    # One shared covariance: the smoothed-field path.
    cov = np.diag([0.3, 0.12])
    shared = (ndtr((7.5 - means[:, 0]) / math.sqrt(0.3)) - ndtr((3.0 - means[:, 0]) / 0.3**0.5)) * (
        ndtr((6.0 - means[:, 1]) / math.sqrt(0.12)) - ndtr((2.5 - means[:, 1]) / 0.12**0.5)
    )
    np.testing.assert_allclose(
        obstacle_mass(grid, means, cov), shared, atol=bilinear_tolerance(cov, 0.05)
    )


def test_mass_of_an_empty_map_is_zero() -> None:
    grid = rasterize([], Region(6.0, 4.0), 0.1)
    means = np.random.default_rng(2).uniform(-1, 7, size=(50, 2))
    assert np.all(obstacle_mass(grid, means, 0.5 * np.eye(2)) == 0.0)
    covs = np.stack([np.eye(2) * (0.1 + 0.01 * i) for i in range(50)])
    assert np.all(obstacle_mass(grid, means, covs) == 0.0)
    assert obstacle_mass(grid, np.zeros((0, 2)), np.eye(2)).shape == (0,)


def test_rotated_covariance_and_circle_match_quadrature() -> None:
    region = Region(8.0, 6.0)
    grid = rasterize([Circle(3.0, 3.0, 0.9), Rect(5.5, 1.0, 6.2, 5.0)], region, 0.05)
    cov = np.array([[0.35, -0.2], [-0.2, 0.3]])
    rng = np.random.default_rng(3)
    means = rng.uniform([1.0, 1.0], [7.0, 5.0], size=(40, 2))
    reference = quadrature_mass(grid, means, cov)
    exact = mapping._exact_mass(grid, means, np.broadcast_to(cov, (40, 2, 2)))
    np.testing.assert_allclose(exact, reference, atol=1e-5)
    fast = obstacle_mass(grid, means, cov)
    np.testing.assert_allclose(fast, reference, atol=bilinear_tolerance(cov, 0.05))
    assert reference.max() > 0.3  # the test exercises real overlap


def test_field_is_exact_at_cell_centres() -> None:
    """At a cell centre no interpolation happens: the FFT field must equal the exact path."""
    region = Region(6.0, 5.0)
    grid = rasterize([Circle(2.0, 2.5, 0.7), Rect(3.6, 0.5, 4.4, 4.5)], region, 0.05)
    xs, ys = grid.cell_centers()
    rng = np.random.default_rng(4)
    means = np.column_stack([xs[rng.integers(0, 120, 60)], ys[rng.integers(0, 100, 60)]])
    for cov in (np.diag([0.3, 0.2]), np.array([[0.3, 0.12], [0.12, 0.25]])):
        exact = mapping._exact_mass(grid, means, np.broadcast_to(cov, (60, 2, 2)))
        np.testing.assert_allclose(obstacle_mass(grid, means, cov), exact, atol=2e-6)
        field = smoothed_obstacle_field(grid, cov)
        rows, cols, _ = grid.cell_index(means)
        np.testing.assert_allclose(field[rows, cols], exact, atol=2e-6)


def test_mass_outside_the_region_counts_as_free() -> None:
    region = Region(5.0, 4.0)
    grid = OccupancyGrid(np.ones((40, 50), dtype=bool), 0.1)  # everything occupied
    cov = np.diag([0.4, 0.25])
    means = np.array([[0.0, 0.0], [2.5, 2.0], [5.3, 1.0], [-0.5, 4.2], [20.0, 20.0]])
    sx, sy = math.sqrt(0.4), 0.5
    expected = (ndtr((5.0 - means[:, 0]) / sx) - ndtr(-means[:, 0] / sx)) * (
        ndtr((4.0 - means[:, 1]) / sy) - ndtr(-means[:, 1] / sy)
    )
    np.testing.assert_allclose(
        obstacle_mass(grid, means, cov), expected, atol=bilinear_tolerance(cov, 0.1)
    )
    exact = mapping._exact_mass(grid, means, np.broadcast_to(cov, (5, 2, 2)))
    np.testing.assert_allclose(exact, expected, atol=1e-6)
    assert region.width == 5.0


def test_grouped_covariances_equal_per_group_evaluation() -> None:
    grid = rasterize([Circle(4.0, 3.0, 1.0), Rect(6.0, 0.0, 6.5, 4.0)], Region(8.0, 6.0), 0.05)
    rng = np.random.default_rng(5)
    distinct = np.stack([np.array([[0.2 + 0.05 * k, 0.03 * k], [0.03 * k, 0.3]]) for k in range(4)])
    labels = rng.integers(0, 4, 2000)
    means = rng.uniform([0, 0], [8, 6], size=(2000, 2))
    got = obstacle_mass(grid, means, distinct[labels])
    for k in range(4):
        sel = labels == k
        np.testing.assert_allclose(
            got[sel], obstacle_mass(grid, means[sel], distinct[k]), rtol=0, atol=1e-6
        )
    # ... and agree with the exact path to within the interpolation error.
    exact = mapping._exact_mass(grid, means, distinct[labels])
    np.testing.assert_allclose(got, exact, atol=bilinear_tolerance(distinct[0], 0.05))


def test_obstacle_field_local_update_equals_recomputation() -> None:
    region = Region(8.0, 6.0)
    before = rasterize([Circle(2.0, 2.0, 0.8)], region, 0.05)
    after = rasterize([Circle(2.0, 2.0, 0.8), Rect(5.0, 3.0, 6.0, 4.5)], region, 0.05)
    cov = np.array([[0.3, 0.1], [0.1, 0.2]])
    field = ObstacleField(before, cov)
    field.update(after, (5.0, 3.0, 6.0, 4.5))
    np.testing.assert_allclose(field.field, ObstacleField(after, cov).field, atol=1e-6)
    means = np.random.default_rng(6).uniform([0, 0], [8, 6], size=(100, 2))
    np.testing.assert_allclose(field.mass(means), obstacle_mass(after, means, cov), atol=1e-6)


@pytest.mark.parametrize(
    "covariances, message",
    [
        (np.array([[1.0, 2.0], [2.0, 1.0]]), "not positive definite"),
        (np.array([[1.0, 0.5], [0.0, 1.0]]), "not symmetric"),
        (np.ones((3, 2, 2)), r"covariances must have shape \(2, 2\) or \(2, 2, 2\)"),
        (np.stack([np.eye(2), -np.eye(2)]), r"covariances\[1\] is not positive definite"),
    ],
)
def test_obstacle_mass_rejects_bad_covariances(covariances, message: str) -> None:
    grid = rasterize([Rect(1, 1, 2, 2)], Region(4.0, 4.0), 0.1)
    with pytest.raises(ValueError, match=message):
        obstacle_mass(grid, np.zeros((2, 2)), covariances)


# --------------------------------------------------------------------------------------
# Mappers
# --------------------------------------------------------------------------------------

MAP_REGION = Region(10.0, 8.0)
TRUTH_SHAPES = [Rect(3.0, 0.0, 3.8, 3.0), Rect(3.0, 5.0, 3.8, 8.0), Circle(6.5, 4.0, 0.6)]
SPURIOUS = Rect(1.0, 5.5, 2.0, 6.5)
# Prior: the circle is missing, a spurious block is added, and a wall part is missing.
PRIOR_SHAPES = [Rect(3.0, 0.0, 3.8, 3.0), Rect(3.0, 6.0, 3.8, 8.0), SPURIOUS]
TRUTH = rasterize(TRUTH_SHAPES, MAP_REGION, 0.05)
PRIOR = rasterize(PRIOR_SHAPES, MAP_REGION, 0.05)
FEATURE_SPACING = float(MAPPER_OPTIONS["hilbert"]["feature_spacing"])  # type: ignore[arg-type]


def lattice(x0: float, x1: float, y0: float, y1: float, step: float) -> np.ndarray:
    gx, gy = np.meshgrid(np.arange(x0, x1 + 1e-9, step), np.arange(y0, y1 + 1e-9, step))
    return np.column_stack([gx.ravel(), gy.ravel()]) + 0.013  # off the cell lattice


def distance_to_edge(truth: OccupancyGrid) -> np.ndarray:
    inside = ndimage.distance_transform_edt(truth.occupied)
    outside = ndimage.distance_transform_edt(~truth.occupied)
    return np.where(truth.occupied, inside, outside) * truth.resolution


@pytest.fixture(params=["hilbert", "grid"])
def kind(request) -> str:
    return request.param


def test_mapper_learns_the_truth_where_sensed(kind: str) -> None:
    mapper = make_mapper(kind, truth=TRUTH, prior=PRIOR, sensor_radius=1.0)
    robots = lattice(0.5, 8.0, 0.5, 7.5, 1.0)  # covers x <= ~9 km
    update = mapper.update(robots)
    assert update.changed
    m = mapper.obstacle_map()
    assert m.shape == TRUTH.shape and m.resolution == TRUTH.resolution
    assert m.origin == TRUTH.origin
    observed = mapper.observed_mask()
    np.testing.assert_array_equal(observed, sensed_mask(TRUTH, robots, 1.0))
    far = observed & (distance_to_edge(TRUTH) > FEATURE_SPACING)
    agree = np.mean(m.occupied[far] == TRUTH.occupied[far])
    assert agree >= 0.99, agree
    # The spurious prior block disappears, the missing circle and wall part appear.
    spurious = rasterize([SPURIOUS], MAP_REGION, 0.05).occupied
    assert observed[spurious].all()
    assert not m.occupied[spurious & far].any()
    assert m.occupied[spurious].mean() < 0.01
    missing = TRUTH.occupied & ~PRIOR.occupied
    assert observed[missing].all() and m.occupied[missing & far].all()
    assert m.occupied[missing].mean() > 0.95  # the misses hug the obstacle's edge
    # h is a probability; m = h > 0.5, and (Hilbert) every cell sensed occupied.
    h = mapper.occupancy_probability()
    assert h.shape == TRUTH.shape and np.all((h >= 0) & (h <= 1))
    hits = observed & TRUTH.occupied if kind == "hilbert" else np.zeros_like(observed)
    np.testing.assert_array_equal(m.occupied, (h > 0.5) | hits)


def test_unsensed_space_keeps_the_prior(kind: str) -> None:
    mapper = make_mapper(kind, truth=TRUTH, prior=PRIOR, sensor_radius=1.0)
    mapper.update(lattice(5.5, 7.5, 2.5, 5.5, 1.0))  # around the missing circle only
    observed = mapper.observed_mask()
    assert observed.any() and not observed.all()
    # The Hilbert map generalises within the support of the features it trained (2 x
    # cutoff x length scale); beyond that h is exactly the prior's.
    reach = 2 * 3.0 * 0.25 + 0.1
    far = ndimage.distance_transform_edt(~observed) * TRUTH.resolution > reach
    prior_logit = 2.0
    expected = expit(np.where(PRIOR.occupied, prior_logit, -prior_logit))
    np.testing.assert_allclose(mapper.occupancy_probability()[far], expected[far], atol=1e-12)
    np.testing.assert_array_equal(mapper.obstacle_map().occupied[far], PRIOR.occupied[far])
    assert far.sum() > 0.25 * far.size


def test_map_update_covers_every_changed_cell(kind: str) -> None:
    mapper = make_mapper(kind, truth=TRUTH, prior=PRIOR, sensor_radius=0.8)
    rng = np.random.default_rng(8)
    robots = rng.uniform([0.2, 0.2], [2.0, 7.8], size=(30, 2))
    previous = mapper.obstacle_map().occupied.copy()
    np.testing.assert_array_equal(previous, PRIOR.occupied)
    saw_change = False
    for _ in range(12):
        update = mapper.update(robots)
        current = mapper.obstacle_map().occupied
        changed = current != previous
        assert isinstance(update, MapUpdate)
        assert update.changed == bool(changed.any())
        assert update.n_changed_cells == int(changed.sum())
        if update.changed:
            saw_change = True
            x0, y0, x1, y1 = update.bbox
            assert all(isinstance(v, float) for v in update.bbox)
            rows, cols = np.nonzero(changed)
            res = TRUTH.resolution
            # Every changed cell lies inside the box, and the box is tight.
            assert (cols * res >= x0 - 1e-9).all() and ((cols + 1) * res <= x1 + 1e-9).all()
            assert (rows * res >= y0 - 1e-9).all() and ((rows + 1) * res <= y1 + 1e-9).all()
            assert math.isclose(cols.min() * res, x0) and math.isclose((cols.max() + 1) * res, x1)
            assert math.isclose(rows.min() * res, y0) and math.isclose((rows.max() + 1) * res, y1)
        else:
            assert update.bbox is None and update.n_changed_cells == 0
        previous = current.copy()
        robots = robots + np.array([0.6, 0.0])  # sweep right across the walls
    assert saw_change


def test_sensing_known_cells_again_changes_nothing() -> None:
    mapper = make_mapper("hilbert", truth=TRUTH, prior=PRIOR, sensor_radius=1.0)
    robots = lattice(5.5, 7.5, 2.5, 5.5, 1.0)
    assert mapper.update(robots).changed
    h = mapper.occupancy_probability()
    grid_before = mapper.obstacle_map()
    assert mapper.update(robots) == MapUpdate(False, None, 0)
    assert mapper.update(robots + 0.02) == MapUpdate(False, None, 0)  # only known, agreeing
    np.testing.assert_array_equal(mapper.occupancy_probability(), h)
    assert mapper.obstacle_map() is grid_before  # cached while unchanged
    assert mapper.update(np.zeros((0, 2))) == MapUpdate(False, None, 0)


def test_hilbert_windowed_updates_match_a_global_evaluation() -> None:
    """The map kept window by window equals h(x) evaluated from the weights everywhere."""
    mapper = make_mapper("hilbert", truth=TRUTH, prior=PRIOR, sensor_radius=1.0)
    assert isinstance(mapper, HilbertMapper)
    rng = np.random.default_rng(9)
    for _ in range(4):
        mapper.update(rng.uniform([0, 0], [10, 8], size=(6, 2)))
    xs, ys = TRUTH.cell_centers()
    gx, gy = np.meshgrid(xs, ys)
    h_global = mapper.probability_at(np.column_stack([gx.ravel(), gy.ravel()]))
    np.testing.assert_allclose(
        mapper.occupancy_probability().ravel(), h_global, rtol=1e-9, atol=1e-12
    )


def test_grid_mapper_log_odds_closed_form() -> None:
    mapper = make_mapper(
        "grid",
        truth=TRUTH,
        prior=PRIOR,
        sensor_radius=1.0,
        prior_logit=1.0,
        hit_logit=0.75,
        miss_logit=-0.5,
        clamp_logit=2.0,
    )
    assert isinstance(mapper, GridMapper)
    robots = np.array([[3.4, 2.5], [1.5, 6.0]])
    sensed = sensed_mask(TRUTH, robots, 1.0)
    for k in range(1, 4):
        mapper.update(robots)
        prior = np.where(PRIOR.occupied, 1.0, -1.0)
        step = np.where(TRUTH.occupied, 0.75, -0.5)
        # Clamping binds only after it is reached; here |prior + k step| <= 2 until k = 3.
        expected = np.where(sensed, np.clip(prior + k * step, -2.0, 2.0), prior)
        if k == 3:
            expected = np.where(sensed, np.clip(prior + 2 * step, -2, 2) + step, prior)
            expected = np.clip(expected, -2.0, 2.0)
        np.testing.assert_allclose(mapper.occupancy_probability(), expit(expected))


def test_mapper_with_occlusion_does_not_see_behind_walls(kind: str) -> None:
    robot = np.array([[2.5, 1.5]])  # west of the wall x in [3, 3.8], y in [0, 3]
    plain = make_mapper(kind, truth=TRUTH, prior=PRIOR, sensor_radius=2.0)
    occluded = make_mapper(kind, truth=TRUTH, prior=PRIOR, sensor_radius=2.0, occlusion=True)
    plain.update(robot)
    occluded.update(robot)
    rows, cols, _ = TRUTH.cell_index([[4.2, 1.5]])  # east of the wall, in range
    assert plain.observed_mask()[rows[0], cols[0]]
    assert not occluded.observed_mask()[rows[0], cols[0]]
    np.testing.assert_array_equal(
        occluded.observed_mask(), sensed_mask(TRUTH, robot, 2.0, occlusion=True)
    )


def test_make_mapper_validates_kind_and_options() -> None:
    with pytest.raises(ValueError, match="unknown mapper kind 'octomap'; expected one of hilbert"):
        make_mapper("octomap", truth=TRUTH, prior=PRIOR, sensor_radius=1.0)
    with pytest.raises(
        ValueError, match=r"unknown option\(s\) 'spacing'.*allowed: feature_spacing"
    ):
        make_mapper("hilbert", truth=TRUTH, prior=PRIOR, sensor_radius=1.0, spacing=0.2)
    with pytest.raises(ValueError, match="hit_logit must be > 0"):
        make_mapper("grid", truth=TRUTH, prior=PRIOR, sensor_radius=1.0, hit_logit=-1.0)
    with pytest.raises(ValueError, match="max_rounds must be an integer"):
        make_mapper("hilbert", truth=TRUTH, prior=PRIOR, sensor_radius=1.0, max_rounds=0.5)
    with pytest.raises(ValueError, match="sensor_radius must be a positive"):
        make_mapper("grid", truth=TRUTH, prior=PRIOR, sensor_radius=0.0)
    coarse = rasterize([], MAP_REGION, 0.1)
    with pytest.raises(ValueError, match="prior must have the geometry of truth"):
        make_mapper("grid", truth=TRUTH, prior=coarse, sensor_radius=1.0)


@pytest.mark.parametrize("name, cls", [("hilbert", HilbertMapper), ("grid", GridMapper)])
def test_mapper_options_table_matches_the_constructors(name: str, cls: type) -> None:
    params = inspect.signature(cls).parameters
    keyword_only = {
        k: p.default for k, p in params.items() if p.kind is inspect.Parameter.KEYWORD_ONLY
    }
    assert keyword_only == MAPPER_OPTIONS[name]


def test_hilbert_options_take_effect() -> None:
    fine = make_mapper("hilbert", truth=TRUTH, prior=PRIOR, sensor_radius=1.0)
    coarse = make_mapper(
        "hilbert", truth=TRUTH, prior=PRIOR, sensor_radius=1.0, feature_spacing=0.5
    )
    assert isinstance(fine, HilbertMapper) and isinstance(coarse, HilbertMapper)
    assert fine.n_features == 41 * 33 and coarse.n_features == 21 * 17
    strong = make_mapper("hilbert", truth=TRUTH, prior=PRIOR, sensor_radius=1.0, prior_logit=3.0)
    np.testing.assert_allclose(
        strong.occupancy_probability(), expit(np.where(PRIOR.occupied, 3.0, -3.0))
    )


def _reference_views(mapper) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The MapUpdate grids and the cells near a contradiction by their whole-grid formulas
    (the definitions in mapping/base.py before they were kept incrementally)."""
    occupied, observed = mapper.obstacle_map().occupied, mapper.observed_mask()
    belief = occupied & mapper.prior.occupied & ~observed
    freed = mapper._freed_at >= 0
    near = np.zeros_like(freed)
    doubted = np.zeros_like(freed)
    if freed.any():
        distance = ndimage.distance_transform_edt(~freed)
        near = distance * mapper.truth.resolution <= mapper.sensor_radius
        parts, n_parts = ndimage.label(
            mapper._known_occupied | occupied, structure=np.ones((3, 3), dtype=bool)
        )
        latest = np.full(n_parts + 1, -1, dtype=np.int64)
        np.maximum.at(latest, parts[freed], mapper._freed_at[freed])
        latest[0] = -1
        since = latest[parts]
        stale = (since >= 0) & ((mapper._seen_at < since) | (observed & ~mapper._labels))
        doubted = occupied & stale & near
    return belief, occupied & observed, doubted, near


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_incremental_map_views_equal_the_whole_grid_formulas(kind: str, seed: int) -> None:
    """Random obstacles, a random prior (spurious and missing blocks), a random walk of a few
    robots and a world that changes twice: after every update the cells near a
    contradiction (windowed distance transforms), the doubted cells (windowed, cached
    components, updated by what was sensed) and the belief-only and sensed-occupied grids
    (cached) equal their definitions evaluated on the whole grid."""
    rng = np.random.default_rng(seed)
    region = Region(6.0, 5.0)

    def blocks(n: int) -> list[Rect]:
        lo = rng.uniform([0.0, 0.0], [5.0, 4.0], size=(n, 2))
        return [
            Rect(x, y, x + w, y + h)
            for (x, y), (w, h) in zip(lo, rng.uniform(0.1, 1.0, size=(n, 2)), strict=True)
        ]

    walls = blocks(8)
    truth = rasterize(walls, region, 0.1)
    prior = rasterize(walls[:5] + blocks(3), region, 0.1)  # misses 3, invents 3
    mapper = make_mapper(kind, truth=truth, prior=prior, sensor_radius=0.6)
    robots = rng.uniform([0.0, 0.0], [6.0, 5.0], size=(4, 2))
    saw_doubt = False
    for step in range(40):
        if step in (15, 28):  # the world changes: an obstacle goes, another comes
            walls = walls[1:] + blocks(1)
            mapper.set_truth(rasterize(walls, region, 0.1))
        update = mapper.update(robots)
        belief, sensed_occupied, doubted, near = _reference_views(mapper)
        np.testing.assert_array_equal(update.belief_only.occupied, belief)
        np.testing.assert_array_equal(update.sensed_occupied.occupied, sensed_occupied)
        np.testing.assert_array_equal(update.doubted.occupied, doubted)
        np.testing.assert_array_equal(mapper.doubted_mask(), doubted)
        np.testing.assert_array_equal(mapper._near_freed, near)
        saw_doubt |= bool(doubted.any())
        robots = np.clip(robots + rng.normal(0.0, 0.4, size=robots.shape), 0.0, 5.99)
    assert saw_doubt  # the doubt bookkeeping was exercised


def test_hilbert_map_holds_a_thin_wall_the_classifier_misses() -> None:
    """A wall one cell thick (0.05 km, a fifth of the feature spacing) and one cell long
    stubs, seen from both sides: the smooth classifier alone (h > 0.5) leaves some of their
    cells free, many free cells around outweighing them; m holds every cell the sensor saw
    occupied, and stays h > 0.5 elsewhere."""
    region = Region(4.0, 3.0)
    shapes = [Rect(2.0, 0.5, 2.05, 2.5), Rect(1.0, 1.5, 1.05, 1.55), Rect(3.0, 0.7, 3.05, 0.75)]
    truth = rasterize(shapes, region, 0.05)
    prior = rasterize([], region, 0.05)
    mapper = make_mapper("hilbert", truth=truth, prior=prior, sensor_radius=1.0)
    mapper.update(lattice(0.5, 3.5, 0.5, 2.5, 0.5))
    observed = mapper.observed_mask()
    assert observed[truth.occupied].all()
    h = mapper.occupancy_probability()
    assert (truth.occupied & (h <= 0.5)).sum() >= 2  # the classifier misses wall cells
    m = mapper.obstacle_map().occupied
    assert m[truth.occupied].all()  # no sensed obstacle is free in m
    np.testing.assert_array_equal(m & ~truth.occupied, (h > 0.5) & ~truth.occupied)


def test_hilbert_map_releases_a_held_cell_sensed_free_after_a_change() -> None:
    """A cell held by the sensed-occupied rule and then, the world changed, sensed free
    leaves m (the rule keeps the last observation, not the first)."""
    region = Region(4.0, 3.0)
    stub = [Rect(1.0, 1.5, 1.05, 1.55)]
    truth = rasterize(stub, region, 0.05)
    prior = rasterize([], region, 0.05)
    mapper = make_mapper("hilbert", truth=truth, prior=prior, sensor_radius=1.0)
    robots = lattice(0.5, 1.5, 1.0, 2.0, 0.5)
    mapper.update(robots)
    assert mapper.obstacle_map().occupied[truth.occupied].all()
    mapper.set_truth(prior)  # the stub is gone
    update = mapper.update(robots)
    assert update.changed
    assert not mapper.obstacle_map().occupied[truth.occupied].any()


def test_obstacle_field_repeated_local_updates_follow_every_map() -> None:
    # equal-sized boxes reuse one cached kernel spectrum; the field is updated in place
    region = Region(8.0, 6.0)
    cov = np.array([[0.3, 0.1], [0.1, 0.2]])
    boxes = [(1.0, 1.0, 2.0, 2.0), (5.0, 3.0, 6.0, 4.0), (3.0, 4.0, 4.0, 5.0), (5.0, 3.0, 6.0, 4.0)]
    shapes: list = []
    grid = rasterize(shapes, region, 0.05)
    field = ObstacleField(grid, cov)
    first = field.field
    for k, box in enumerate(boxes):
        # the last box removes the rectangle the second one added
        shapes = [shapes[0], shapes[2]] if k == 3 else [*shapes, Rect(*box)]
        new = rasterize(shapes, region, 0.05)
        field.update(new, box)
        np.testing.assert_allclose(field.field, ObstacleField(new, cov).field, atol=1e-6)
    assert not first.any()  # a field taken earlier is a copy: updates leave it alone
    assert len(field._kernel_spectra) == 1  # four boxes of one size: one FFT shape
