"""Tests for adoc_cvx.world: shapes and their validation, rasterization, range sensing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adoc_cvx.exceptions import ConfigError
from adoc_cvx.world import (
    Circle,
    OccupancyGrid,
    Polygon,
    Rect,
    Region,
    parse_obstacles,
    rasterize,
    sensed_mask,
)
from adoc_cvx.world import sensing as world

REGION = Region(20.0, 16.0)


def cell_centre_points(grid: OccupancyGrid) -> np.ndarray:
    xs, ys = grid.cell_centers()
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def brute_disks(grid: OccupancyGrid, positions: np.ndarray, radius: float) -> np.ndarray:
    """Cells whose centre is within radius of some robot, robot by robot."""
    xs, ys = grid.cell_centers()
    out = np.zeros(grid.shape, dtype=bool)
    for px, py in positions:
        dx = xs[None, :] - px
        dy = ys[:, None] - py
        out |= dx * dx + dy * dy <= radius * radius
    return out


# --------------------------------------------------------------------------------------
# Region and shapes
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "width, height", [(0.0, 1.0), (1.0, -2.0), (math.nan, 1.0), (1.0, math.inf)]
)
def test_region_rejects_bad_sizes(width: float, height: float) -> None:
    with pytest.raises(ValueError, match="Region (width|height)"):
        Region(width, height)


def test_region_contains_is_closed() -> None:
    pts = [[0.0, 0.0], [20.0, 16.0], [10.0, 8.0], [-1e-9, 5.0], [5.0, 16.000001]]
    np.testing.assert_array_equal(REGION.contains(pts), [True, True, True, False, False])


def test_rect_and_circle_contains_closed_forms() -> None:
    rect = Rect(1.0, 2.0, 3.0, 5.0)
    pts = np.array([[1.0, 2.0], [3.0, 5.0], [2.0, 3.0], [0.999, 3.0], [2.0, 5.001]])
    np.testing.assert_array_equal(rect.contains(pts), [True, True, True, False, False])
    assert rect.kind == "rect" and rect.area == pytest.approx(6.0)
    circle = Circle(0.0, 0.0, 0.5)  # boundary points exactly representable
    pts = np.array([[0.5, 0.0], [0.0, -0.5], [0.3, 0.3], [0.36, 0.36]])
    np.testing.assert_array_equal(circle.contains(pts), [True, True, True, False])
    assert circle.kind == "circle" and circle.area == pytest.approx(math.pi * 0.25)


def test_polygon_contains_matches_triangle_barycentric() -> None:
    a, b, c = np.array([1.0, 1.0]), np.array([4.0, 1.5]), np.array([2.0, 3.5])
    tri = Polygon((tuple(a), tuple(b), tuple(c)))
    rng = np.random.default_rng(0)
    pts = rng.uniform(0.0, 5.0, size=(4000, 2))
    # Barycentric coordinates; skip points within 1e-6 of an edge.
    m = np.column_stack([b - a, c - a])
    lam = np.linalg.solve(m, (pts - a).T).T
    l0 = 1.0 - lam.sum(axis=1)
    inside = (lam[:, 0] > 0) & (lam[:, 1] > 0) & (l0 > 0)
    clear = np.minimum(np.minimum(np.abs(lam[:, 0]), np.abs(lam[:, 1])), np.abs(l0)) > 1e-6
    np.testing.assert_array_equal(tri.contains(pts)[clear], inside[clear])
    assert tri.kind == "polygon"
    assert tri.area == pytest.approx(0.5 * abs(np.linalg.det(m)))


def test_polygon_square_agrees_with_rect_and_accepts_closed_ring() -> None:
    square = Polygon(((1, 1), (3, 1), (3, 4), (1, 4), (1, 1)))
    assert len(square.vertices) == 4
    rect = Rect(1, 1, 3, 4)
    pts = np.random.default_rng(1).uniform(0, 5, size=(2000, 2))
    on_edge = np.isclose(pts, [1, 1]).any(axis=1) | np.isclose(pts, [3, 4]).any(axis=1)
    np.testing.assert_array_equal(square.contains(pts)[~on_edge], rect.contains(pts)[~on_edge])
    assert square.bounds == rect.bounds
    assert square.area == pytest.approx(rect.area)


# --------------------------------------------------------------------------------------
# parse_obstacles
# --------------------------------------------------------------------------------------


def test_parse_obstacles_builds_each_kind() -> None:
    shapes = parse_obstacles(
        [
            {"rect": [7, 0, 8, 2.5]},
            {"circle": [10, 8, 0.8]},
            {"polygon": [[1, 1], [3, 1], [2, 3]]},
        ],
        REGION,
    )
    assert shapes == (
        Rect(7.0, 0.0, 8.0, 2.5),
        Circle(10.0, 8.0, 0.8),
        Polygon(((1.0, 1.0), (3.0, 1.0), (2.0, 3.0))),
    )
    assert [s.kind for s in shapes] == ["rect", "circle", "polygon"]


@pytest.mark.parametrize(
    "item, message",
    [
        ({"circle": [1, 1, 0]}, r"obstacles\.truth\[1\] \(circle\): radius must be > 0, got 0"),
        ({"rect": [3, 1, 3, 2]}, r"obstacles\.truth\[1\] \(rect\): x1 must be > x0"),
        ({"rect": [3, 2, 4, 1]}, r"obstacles\.truth\[1\] \(rect\): y1 must be > y0"),
        ({"rect": [1, 2, 3]}, r"obstacles\.truth\[1\] \(rect\): expected 4 numbers"),
        ({"circle": [1, 2, 3, 4]}, r"obstacles\.truth\[1\] \(circle\): expected 3 numbers"),
        ({"circle": [math.nan, 2, 1]}, r"obstacles\.truth\[1\] \(circle\): .*must be finite"),
        ({"rect": [1, 2, "x", 4]}, r"obstacles\.truth\[1\] \(rect\): expected 4 numbers"),
        ({"square": [1, 2, 3]}, r"obstacles\.truth\[1\]: unknown obstacle kind 'square'.*rect"),
        ({"rect": [1, 1, 2, 2], "circle": [1, 1, 1]}, r"obstacles\.truth\[1\]: expected a mapping"),
        ([1, 2, 3, 4], r"obstacles\.truth\[1\]: expected a mapping"),
        ({"rect": [19, 1, 21, 2]}, r"obstacles\.truth\[1\] \(rect\): must lie inside the region"),
        ({"circle": [0.5, 8, 0.6]}, r"obstacles\.truth\[1\] \(circle\): must lie inside"),
        (
            {"polygon": [[1, 1], [3, 3], [3, 1], [1, 3]]},
            r"obstacles\.truth\[1\] \(polygon\): polygon self-intersects",
        ),
        (
            {"polygon": [[1, 1], [2, 2], [3, 3]]},
            r"obstacles\.truth\[1\] \(polygon\): polygon has zero area",
        ),
        ({"polygon": [[1, 1], [2, 2]]}, r"obstacles\.truth\[1\] \(polygon\): .*at least 3"),
        ({"polygon": [[1, 1], [2], [3, 1]]}, r"obstacles\.truth\[1\] \(polygon\): vertex 1"),
        (
            {"polygon": [[1, 1], [1, 1], [3, 1], [2, 2]]},
            r"obstacles\.truth\[1\] \(polygon\): .*repeated vertex",
        ),
    ],
)
def test_parse_obstacles_names_the_bad_item(item: object, message: str) -> None:
    items = [{"rect": [7, 0, 8, 2.5]}, item]
    with pytest.raises(ConfigError, match=message) as info:
        parse_obstacles(items, REGION, label="obstacles.truth")
    assert isinstance(info.value, ValueError)


def test_polygon_touching_nonadjacent_edges_is_self_intersecting() -> None:
    # Vertex (2, 0) touches the non-adjacent edge (0, 0)-(4, 0): a pinched polygon.
    with pytest.raises(ValueError, match="self-intersects"):
        Polygon(((0, 0), (4, 0), (4, 2), (2, 0), (0, 2)))


def test_parse_obstacles_rejects_non_list() -> None:
    with pytest.raises(ConfigError, match="obstacles: expected a list"):
        parse_obstacles({"rect": [1, 1, 2, 2]}, REGION)  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------
# rasterize
# --------------------------------------------------------------------------------------


def test_rasterize_marks_exactly_the_cells_whose_centre_is_inside() -> None:
    shapes = parse_obstacles(
        [
            {"rect": [7, 0, 8, 2.5]},
            {"circle": [10, 8, 0.8]},
            {"polygon": [[1, 1], [4, 1.5], [2, 3.5]]},
            {"polygon": [[14, 2], [18, 2], [18, 6], [16, 3.5], [14, 6]]},  # non-convex
        ],
        REGION,
    )
    grid = rasterize(shapes, REGION, 0.05)
    assert grid.shape == (320, 400) and grid.resolution == 0.05 and grid.origin == (0.0, 0.0)
    centres = cell_centre_points(grid)
    expected = np.zeros(len(centres), dtype=bool)
    for shape in shapes:
        expected |= shape.contains(centres)
    np.testing.assert_array_equal(grid.occupied.ravel(), expected)


@pytest.mark.parametrize(
    "shape",
    [
        Rect(2.13, 3.07, 5.91, 4.44),
        Circle(9.3, 7.7, 1.37),
        Polygon(((11.0, 1.0), (17.5, 2.2), (13.1, 9.9))),
    ],
)
@pytest.mark.parametrize("resolution", [0.05, 0.1])
def test_rasterized_area_within_a_perimeter_of_cells(shape, resolution: float) -> None:
    grid = rasterize([shape], REGION, resolution)
    area = grid.occupied.sum() * resolution**2
    x0, y0, x1, y1 = shape.bounds
    if isinstance(shape, Rect):
        perimeter = 2 * (x1 - x0 + y1 - y0)
    elif isinstance(shape, Circle):
        perimeter = 2 * math.pi * shape.r
    else:
        v = np.asarray(shape.vertices)
        perimeter = float(np.linalg.norm(v - np.roll(v, -1, axis=0), axis=1).sum())
    assert abs(area - shape.area) <= perimeter * resolution


def test_rasterize_rejects_resolution_not_dividing_region() -> None:
    with pytest.raises(ValueError, match="width 20 km is not a whole number of 0.3 km cells"):
        rasterize([], REGION, 0.3)
    with pytest.raises(ValueError, match="resolution must be a positive"):
        rasterize([], REGION, 0.0)


# --------------------------------------------------------------------------------------
# Sensing
# --------------------------------------------------------------------------------------

SMALL = Region(4.0, 3.0)


@pytest.mark.parametrize("n_robots", [1, 9, 40])
def test_sensed_mask_equals_union_of_disks(n_robots: int) -> None:
    grid = rasterize([], SMALL, 0.05)
    rng = np.random.default_rng(n_robots)
    pos = rng.uniform([-0.8, -0.8], [4.8, 3.8], size=(n_robots, 2))  # some outside W
    got = sensed_mask(grid, pos, 0.7)
    np.testing.assert_array_equal(got, brute_disks(grid, pos, 0.7))


def test_sensed_mask_dense_and_interval_methods_agree_with_brute_force() -> None:
    grid = rasterize([], SMALL, 0.05)
    rng = np.random.default_rng(7)
    # A clustered swarm leaves holes and a ragged frontier for the dense method's band.
    pos = np.vstack(
        [
            rng.normal([1.0, 1.0], 0.3, size=(1500, 2)),
            rng.uniform([2.5, 0.0], [4.5, 3.5], size=(200, 2)),
        ]
    )
    truth = brute_disks(grid, pos, 0.5)
    np.testing.assert_array_equal(world._disk_union_dense(grid, pos, 0.5), truth)
    np.testing.assert_array_equal(world._disk_union_intervals(grid, pos, 0.5), truth)
    np.testing.assert_array_equal(sensed_mask(grid, pos, 0.5), truth)  # picks dense here


def test_sensed_mask_on_ties_and_windows_equals_brute_force() -> None:
    # Disk ends exactly on cell centres (robots on centres and cell corners, radii that are
    # whole and half cells: the tie path), sub-ulp nudges of those, disk tops grazing a row,
    # and swarms in a corner or outside the grid (the window clipped, or empty).
    grid = OccupancyGrid(np.zeros((30, 40), dtype=bool), 0.25, origin=(-1.0, 2.0))
    rng = np.random.default_rng(3)
    cells = rng.integers(0, 30, size=(60, 2))
    centres = np.column_stack([-1.0 + (cells[:, 1] + 0.5) * 0.25, 2.0 + (cells[:, 0] + 0.5) * 0.25])
    corners = centres - 0.125
    nudged = centres + rng.choice([-1.0, 1.0], size=centres.shape) * np.spacing(centres)
    for radius in (0.25, 0.5, 0.75, 1.0, 0.625, 0.3):
        for pos in (centres, corners, nudged, centres[:3], corners[:1] + [[12.0, 0.0]]):
            got = sensed_mask(grid, pos, radius)
            np.testing.assert_array_equal(got, brute_disks(grid, pos, radius))
    far = np.array([[20.0, 30.0], [25.0, 31.0]])  # every disk misses the grid
    assert not sensed_mask(grid, far, 1.0).any()
    edge = np.array([[-1.0 - 0.3, 2.0 + 3.0]])  # outside, the disk reaches column 0
    np.testing.assert_array_equal(sensed_mask(grid, edge, 0.5), brute_disks(grid, edge, 0.5))


def test_sensed_mask_disk_is_closed() -> None:
    # Binary-exact geometry: cells of 0.25 km, robot at a cell centre, r = 4 cells.
    grid = OccupancyGrid(np.zeros((20, 20), dtype=bool), 0.25)
    got = sensed_mask(grid, [[2.625, 2.625]], 1.0)  # centre of cell (10, 10)
    assert got[10, 14] and got[10, 6] and got[14, 10] and got[6, 10]
    assert not got[10, 15] and not got[13, 13]  # (3, 3) cells away: 0.75 * sqrt(2) > 1
    assert got.sum() == int(np.sum(brute_disks(grid, np.array([[2.625, 2.625]]), 1.0)))


def test_sensed_mask_empty_and_invalid_inputs() -> None:
    grid = rasterize([], SMALL, 0.1)
    assert not sensed_mask(grid, np.zeros((0, 2)), 1.0).any()
    with pytest.raises(ValueError, match="radius must be a positive"):
        sensed_mask(grid, [[1.0, 1.0]], 0.0)
    with pytest.raises(ValueError, match="positions contain non-finite"):
        sensed_mask(grid, [[math.nan, 1.0]], 1.0)
    with pytest.raises(ValueError, match=r"positions must have shape \(n, 2\)"):
        sensed_mask(grid, np.zeros((3, 3)), 1.0)
    other = rasterize([], Region(4.0, 3.0), 0.05)
    with pytest.raises(ValueError, match="truth must have the geometry of grid"):
        sensed_mask(grid, [[1.0, 1.0]], 1.0, occlusion=True, truth=other)


def test_occlusion_hides_cells_behind_a_wall() -> None:
    truth = rasterize([Rect(2.0, 0.5, 2.2, 2.5)], SMALL, 0.05)
    robot = np.array([[1.2, 1.5]])
    seen = sensed_mask(truth, robot, 1.5, occlusion=True)
    plain = sensed_mask(truth, robot, 1.5)
    rows, cols, _ = truth.cell_index([[2.5, 1.5], [1.6, 1.5], [2.025, 1.5], [1.2, 2.9]])
    behind, front, wall_face, side = zip(rows, cols, strict=True)
    assert plain[behind] and not seen[behind]  # in range but behind the wall
    assert seen[front] and seen[wall_face] and seen[side]
    assert not (seen & ~plain).any()  # occlusion only removes cells
    # No occupied cell within reach: occlusion changes nothing.
    free = rasterize([], SMALL, 0.05)
    np.testing.assert_array_equal(sensed_mask(free, robot, 1.5, occlusion=True), plain)


def _segment_distances(p: np.ndarray, q: np.ndarray, centres: np.ndarray) -> np.ndarray:
    d = q - p
    t = np.clip(((centres - p) @ d) / max(float(d @ d), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p + t[:, None] * d - centres, axis=1)


def test_occlusion_agrees_with_segment_geometry() -> None:
    """A cell whose sight line stays clear of every occupied cell square is seen; one whose
    sight line passes within res / 4 of an occupied cell's centre is hidden."""
    shapes = [Rect(1.0, 1.0, 1.3, 2.4), Circle(2.8, 1.0, 0.35), Rect(2.0, 2.2, 3.4, 2.35)]
    truth = rasterize(shapes, SMALL, 0.05)
    res = truth.resolution
    xs, ys = truth.cell_centers()
    occ_r, occ_c = np.nonzero(truth.occupied)
    occ_centres = np.column_stack([xs[occ_c], ys[occ_r]])
    robots = np.array([[0.6, 1.7], [2.2, 1.6], [3.6, 2.8]])
    seen = sensed_mask(truth, robots, 1.2, occlusion=True)
    for robot in robots:
        rr, rc, _ = truth.cell_index(robot[None, :])
        disk = brute_disks(truth, robot[None, :], 1.2)
        for r, c in zip(*np.nonzero(disk), strict=True):
            keep = ~(((occ_r == r) & (occ_c == c)) | ((occ_r == rr[0]) & (occ_c == rc[0])))
            dist = _segment_distances(robot, np.array([xs[c], ys[r]]), occ_centres[keep])
            if dist.size == 0 or dist.min() > res * math.sqrt(2) / 2 + 1e-12:
                assert seen[r, c], (robot, r, c)
            elif dist.min() < res / 4 and not _seen_by_other(robots, robot, truth, r, c, seen):
                assert not seen[r, c], (robot, r, c)


def _seen_by_other(robots, robot, truth, r, c, seen) -> bool:
    """Whether another robot could have revealed cell (r, c) (then skip the hidden check)."""
    others = robots[~np.all(robots == robot, axis=1)]
    xs, ys = truth.cell_centers()
    return bool(np.any(np.hypot(others[:, 0] - xs[c], others[:, 1] - ys[r]) <= 1.2))


def test_occlusion_equals_the_sampled_segment_rule_brute_force() -> None:
    """The documented rule, cell by cell: seen iff no sample point t = k / S (0 < k < S,
    S = ceil(3 r / res) + 1) of the segment robot -> cell centre lies in an occupied cell
    other than the target cell and the robot's cell."""
    shapes = [Rect(1.0, 0.4, 1.2, 2.0), Circle(2.6, 1.9, 0.4), Rect(2.9, 0.2, 3.6, 0.5)]
    truth = rasterize(shapes, SMALL, 0.05)
    res, (ny, nx) = truth.resolution, truth.shape
    xs, ys = truth.cell_centers()
    radius = 0.9
    n_samples = math.ceil(3 * radius / res) + 1
    t = np.arange(1, n_samples) / n_samples
    robots = np.array([[0.55, 1.25], [1.9, 1.1], [3.3, 1.05], [2.55, 2.85], [0.3, 2.9]])
    expected = np.zeros(truth.shape, dtype=bool)
    for px, py in robots:
        rr, rc = int(py // res), int(px // res)
        for r, c in zip(*np.nonzero(brute_disks(truth, np.array([[px, py]]), radius)), strict=True):
            sc = np.floor((px + t * (xs[c] - px)) / res).astype(int)
            sr = np.floor((py + t * (ys[r] - py)) / res).astype(int)
            ok = (sr >= 0) & (sr < ny) & (sc >= 0) & (sc < nx)
            hit = np.zeros(t.size, dtype=bool)
            hit[ok] = truth.occupied[sr[ok], sc[ok]]
            hit &= ~((sr == r) & (sc == c)) & ~((sr == rr) & (sc == rc))
            expected[r, c] |= not hit.any()
    np.testing.assert_array_equal(sensed_mask(truth, robots, radius, occlusion=True), expected)


def test_validate_means_reads_points_and_names_the_problem():
    from adoc_cvx.world import validate_means

    np.testing.assert_array_equal(validate_means([1.0, 2.0]), [[1.0, 2.0]])
    assert validate_means(np.zeros((0, 2))).shape == (0, 2)
    with pytest.raises(ValueError, match=r"means must have shape \(n, 2\), got \(3,\)"):
        validate_means([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="non-finite"):
        validate_means([[0.0, np.nan]])


# --------------------------------------------------------------------------------------
# OccupancyGrid.segments_blocked: the one "sample a segment against a grid" primitive


def _brute_force_blocked(grid: OccupancyGrid, start, end, n_samples: int = 2000) -> bool:
    """Fine sampling, point by point: a sample t = k / n (0 < k <= n) outside the grid or in
    an occupied cell blocks."""
    (ny, nx), res, (x0, y0) = grid.shape, grid.resolution, grid.origin
    for k in range(1, n_samples + 1):
        x = start[0] + k / n_samples * (end[0] - start[0])
        y = start[1] + k / n_samples * (end[1] - start[1])
        col, row = math.floor((x - x0) / res), math.floor((y - y0) / res)
        if not (0 <= col < nx and 0 <= row < ny) or grid.occupied[row, col]:
            return True
    return False


def _chord(start, end, box) -> float | None:
    """Parameter length of the segment's part inside the closed box (x0, x1, y0, y1)
    (Liang-Barsky), None if they do not meet."""
    lo, hi = 0.0, 1.0
    for axis, (b0, b1) in enumerate((box[:2], box[2:])):
        d = end[axis] - start[axis]
        if d == 0.0:
            if not b0 <= start[axis] <= b1:
                return None
            continue
        ta, tb = sorted(((b0 - start[axis]) / d, (b1 - start[axis]) / d))
        lo, hi = max(lo, ta), min(hi, tb)
    return hi - lo if lo <= hi else None


def test_segments_blocked_agrees_with_brute_force_sampling_and_exact_geometry() -> None:
    """Random segments from free cells on a small grid: a segment that stays clear of every
    occupied cell is free, one whose crossing of an occupied cell is longer (L1) than the
    sample spacing (half a cell) is blocked; fine point-by-point sampling agrees on both.
    Segments with shorter crossings (corner clips) are the documented blind spot."""
    rng = np.random.default_rng(5)
    res, origin = 0.5, (-1.0, 0.5)
    grid = OccupancyGrid(rng.random((8, 8)) < 0.25, res, origin)
    boxes = [
        (
            origin[0] + c * res,
            origin[0] + (c + 1) * res,
            origin[1] + r * res,
            origin[1] + (r + 1) * res,
        )
        for r, c in zip(*np.nonzero(grid.occupied), strict=True)
    ]
    lo, hi = np.array(origin) + 1e-6, np.array(origin) + 8 * res - 1e-6
    starts = rng.uniform(lo, hi, size=(600, 2))
    starts = starts[~grid.is_occupied(starts)][:300]
    ends = rng.uniform(lo, hi, size=starts.shape)
    got = grid.segments_blocked(starts, ends - starts)
    spacing = 0.5 * res
    n_blocked = n_free = 0
    for start, end, blocked in zip(starts, ends, got, strict=True):
        l1 = float(np.abs(end - start).sum())
        chords = [c for c in (_chord(start, end, box) for box in boxes) if c is not None]
        if any(c * l1 > spacing * (1 + 1e-9) for c in chords):
            assert blocked and _brute_force_blocked(grid, start, end), (start, end)
            n_blocked += 1
        elif not any(
            _chord(start, end, (b[0] - 1e-9, b[1] + 1e-9, b[2] - 1e-9, b[3] + 1e-9)) is not None
            for b in boxes
        ):
            assert not blocked and not _brute_force_blocked(grid, start, end), (start, end)
            n_free += 1
    assert n_blocked > 100 and n_free > 20  # both kinds are exercised


def test_segments_blocked_lets_a_diagonal_cut_between_corner_touching_cells() -> None:
    """Point sampling, half-open cells: the diagonal from cell (0, 0) to cell (1, 1) passes
    exactly through the common corner of the occupied cells (0, 1) and (1, 0), which belongs
    to the free cell (1, 1): not blocked, either way, as fine sampling says too; a parallel
    diagonal 0.3 cells higher crosses the occupied cell (1, 0) and is blocked."""
    occ = np.zeros((4, 4), dtype=bool)
    occ[0, 1] = occ[1, 0] = True
    grid = OccupancyGrid(occ, 1.0)
    starts = np.array([[0.5, 0.5], [1.5, 1.5], [0.2, 0.5]])
    ends = np.array([[1.5, 1.5], [0.5, 0.5], [1.5, 1.8]])
    got = grid.segments_blocked(starts, ends - starts)
    assert got.tolist() == [False, False, True]
    brute = [_brute_force_blocked(grid, s, e) for s, e in zip(starts, ends, strict=True)]
    assert brute == got.tolist()
    # the same corner cut with a step of any length in that direction
    for spacing in (0.01, 0.3, 0.5, 2.0):
        assert not grid.segments_blocked(starts[:2], ends[:2] - starts[:2], spacing=spacing).any()


def test_segments_blocked_keywords() -> None:
    """outside, leave_occupied, skip_end_cells and explicit fractions, each on a case whose
    answer is known by construction."""
    occ = np.zeros((4, 6), dtype=bool)
    occ[:, 3] = True  # a wall at x in [3, 4)
    occ[3, 5] = True  # an occupied corner cell
    grid = OccupancyGrid(occ, 1.0)
    start = np.array([[1.5, 1.5]])
    # through the wall / short of it
    assert grid.segments_blocked(start, [[3.0, 0.0]])[0]
    assert not grid.segments_blocked(start, [[1.4, 0.0]])[0]
    # leaving the region upwards: blocked, free, or the nearest (free) edge cell
    up = [[0.0, 3.0]]
    assert grid.segments_blocked(start, up)[0]
    assert not grid.segments_blocked(start, up, outside="free")[0]
    assert not grid.segments_blocked(start, up, outside="nearest")[0]
    # leaving above cell (3, 4), then passing above the occupied corner cell (3, 5)
    corner = np.array([[4.5, 3.9]]), np.array([[1.0, 0.5]])
    assert grid.segments_blocked(*corner)[0]
    assert not grid.segments_blocked(*corner, outside="free")[0]
    assert grid.segments_blocked(*corner, outside="nearest")[0]
    # a robot standing in the wall may leave it, but not the region
    inside_wall = np.array([[3.5, 1.5]])
    assert grid.segments_blocked(inside_wall, [[0.3, 0.0]])[0]
    assert not grid.segments_blocked(inside_wall, [[0.3, 0.0]], leave_occupied=True)[0]
    assert grid.segments_blocked(inside_wall, [[0.0, 3.0]], leave_occupied=True)[0]
    # line of sight: the end cell (in the wall) is seen, a wall cell before it is not skipped
    assert grid.segments_blocked(start, [[2.0, 0.0]])[0]
    assert not grid.segments_blocked(start, [[2.0, 0.0]], skip_end_cells=True)[0]
    assert grid.segments_blocked(start, [[3.6, 0.0]], skip_end_cells=True)[0]
    # fractions: only the given samples count, per segment when two-dimensional
    two = np.array([[1.5, 1.5], [1.5, 2.5]])
    steps = np.array([[3.0, 0.0], [3.0, 0.0]])
    assert grid.segments_blocked(two, steps, fractions=[0.6]).tolist() == [True, True]
    assert grid.segments_blocked(two, steps, fractions=[[0.6], [0.1]]).tolist() == [True, False]
    assert grid.segments_blocked(np.zeros((0, 2)), np.zeros((0, 2))).shape == (0,)


def test_segment_fractions_bound_the_sample_spacing() -> None:
    """t = k / m with m = ceil(max L1 length / spacing): consecutive samples are at most
    ``spacing`` apart in L1; a zero step still gets its end sampled."""
    grid = OccupancyGrid(np.zeros((10, 10), dtype=bool), 0.1)
    steps = np.array([[0.3, 0.4], [0.0, 0.0], [-0.1, 0.05]])
    t = grid.segment_fractions(steps)
    assert t.tolist() == (np.arange(1, 15) / 14).tolist()  # ceil(0.7 / 0.05) = 14
    assert grid.segment_fractions(np.zeros((2, 2))).tolist() == [1.0]
    assert grid.segment_fractions(steps, spacing=0.7).tolist() == [1.0]
    with pytest.raises(ValueError, match="spacing"):
        grid.segment_fractions(steps, spacing=0.0)
    with pytest.raises(ValueError, match="outside"):
        grid.segments_blocked(steps, steps, outside="wrap")
    with pytest.raises(ValueError, match="starts and displacements"):
        grid.segments_blocked(steps, steps[:2])


def _count_windowed(monkeypatch, name: str) -> list[bool]:
    """Wrap the windowed update ``adoc_cvx.world.grid.<name>``; the list records, per call,
    whether the window was taken (the update returned a field, not None)."""
    import adoc_cvx.world.grid as grid_module

    real = getattr(grid_module, name)
    windowed: list[bool] = []

    def counted(*args):
        out = real(*args)
        windowed.append(out is not None)
        return out

    monkeypatch.setattr(grid_module, name, counted)
    return windowed


def test_distance_field_updated_around_changes_equals_the_full_transform(monkeypatch) -> None:
    # OccupancyGrid.with_occupied updates the distance transform in a window around the
    # changed cells; it must equal the transform from scratch to the bit, on random maps
    # with added and removed blocks (including the only obstacle, and changes at borders)
    windowed = _count_windowed(monkeypatch, "_updated_centre_distance")
    rng = np.random.default_rng(7)
    for _ in range(120):
        ny, nx = (int(v) for v in rng.integers(5, 90, 2))
        grid = OccupancyGrid(rng.random((ny, nx)) < rng.choice([0.0, 0.002, 0.02, 0.2]), 0.1)
        _ = grid.distance_field
        for _ in range(4):
            occupied = grid.occupied.copy()
            r, c = int(rng.integers(0, ny)), int(rng.integers(0, nx))
            h, w = (int(v) for v in rng.integers(1, 5, 2))
            occupied[r : r + h, c : c + w] = bool(rng.random() < 0.5)

            grid = grid.with_occupied(occupied)
            fresh = OccupancyGrid(occupied, 0.1)
            np.testing.assert_array_equal(grid.distance_field, fresh.distance_field)
    assert len(windowed) == 480 and sum(windowed) > 200  # the update path did the work


@pytest.mark.parametrize("kind", ["remove", "mixed"])
def test_distance_field_after_removals_is_windowed_and_equals_the_full_transform(
    monkeypatch, kind: str
) -> None:
    # removals (scattered cells, blocks, a whole obstacle, cells at the border) and removals
    # mixed with additions: the windowed update must be taken and equal the full transform
    windowed = _count_windowed(monkeypatch, "_removed_centre_distance")
    rng = np.random.default_rng(11 if kind == "remove" else 12)
    for _ in range(60):
        ny, nx = (int(v) for v in rng.integers(8, 120, 2))
        grid = OccupancyGrid(rng.random((ny, nx)) < rng.choice([0.01, 0.05, 0.3]), 0.1)
        for _ in range(4):
            _ = grid.distance_field
            occupied = grid.occupied.copy()
            cells = np.flatnonzero(occupied)
            if cells.size == 0:
                break
            pick = rng.choice(cells, size=int(rng.integers(1, min(cells.size, 6) + 1)))
            occupied.flat[pick] = False  # scattered removals
            r, c = int(rng.integers(0, ny)), int(rng.integers(0, nx))
            h, w = (int(v) for v in rng.integers(1, 8, 2))
            occupied[r : r + h, c : c + w] = False  # a block (possibly at a border)
            if kind == "mixed":
                r, c = int(rng.integers(0, ny)), int(rng.integers(0, nx))
                occupied[r : r + 2, c : c + 3] = True
            grid = grid.with_occupied(occupied)
            fresh = OccupancyGrid(occupied, 0.1)
            np.testing.assert_array_equal(grid._centre_distance, fresh._centre_distance)
            np.testing.assert_array_equal(grid.distance_field, fresh.distance_field)
    # every change removed cells; many were updated in a window (the rest, removals spread
    # over most of a small grid, by the full transform, as cheap there)
    assert len(windowed) > 150 and sum(windowed) > 50


def test_removing_every_obstacle_leaves_the_boundary_distance() -> None:
    grid = OccupancyGrid(np.zeros((30, 40), dtype=bool), 0.1)
    occupied = grid.occupied.copy()
    occupied[10:13, 15:19] = True
    walled = grid.with_occupied(occupied)
    _ = walled.distance_field
    cleared = walled.with_occupied(np.zeros((30, 40), dtype=bool))
    rows, cols = np.indices((30, 40))
    to_ring = np.minimum.reduce([rows + 1, 30 - rows, cols + 1, 40 - cols]).astype(float)
    np.testing.assert_array_equal(cleared._centre_distance, to_ring)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_closer_than_is_the_distance_field_threshold(seed: int) -> None:
    """``closer_than`` (a dilation by rows of runs) gives exactly the cells of
    ``distance_field < d`` (a distance transform), including distances at a cell-centre tie,
    the boundary, and reaches beyond the grid."""
    rng = np.random.default_rng(seed)
    occupied = rng.random((37, 53)) < 0.03
    res = 0.05
    distances = (0.0, 0.01, 0.05, 0.075, 0.1, res * (np.sqrt(5) - 0.5), 0.23, 0.4, 0.9, 3.0)
    for distance in distances:
        fast = OccupancyGrid(occupied, res).closer_than(distance)
        slow = OccupancyGrid(occupied, res).distance_field < distance
        assert np.array_equal(fast, slow), distance
    assert OccupancyGrid(np.zeros((9, 9), bool), res).closer_than(0.1)[0].all()
    sparse = np.zeros((40, 40), dtype=bool)
    sparse[20, 20] = True  # a disk around one cell, and the ring beyond the boundary
    near = OccupancyGrid(sparse, 1.0).closer_than(5.0)
    rows, cols = np.indices(sparse.shape)
    centre = np.sqrt((rows - 20.0) ** 2 + (cols - 20.0) ** 2)
    to_ring = np.minimum.reduce([rows + 1, 40 - rows, cols + 1, 40 - cols])
    assert np.array_equal(near, (np.clip(centre - 0.5, 0.0, None) < 5.0) | (to_ring < 5.5))


def test_closer_than_reads_the_distance_field_beyond_the_dilation_reach(monkeypatch) -> None:
    import adoc_cvx.world.grid as grid_module

    occupied = np.random.default_rng(4).random((30, 30)) < 0.05
    monkeypatch.setattr(grid_module, "DILATION_MAX_REACH", 3)
    grid = OccupancyGrid(occupied, 0.1)
    near = grid.closer_than(0.2)  # reach 3: dilated, the field is not computed
    assert "distance_field" not in grid.__dict__
    far = grid.closer_than(0.35)  # reach 5: the field
    assert "distance_field" in grid.__dict__
    assert np.array_equal(near, grid.distance_field < 0.2)
    assert np.array_equal(far, grid.distance_field < 0.35)


def test_same_geometry_compares_shape_resolution_and_origin_not_cells() -> None:
    grid = OccupancyGrid(np.zeros((4, 6), dtype=bool), 0.5, (1.0, 2.0))
    filled = OccupancyGrid(np.ones((4, 6), dtype=bool), 0.5, (1.0, 2.0))
    assert grid.same_geometry(filled) and filled.same_geometry(grid)
    assert not grid.same_geometry(OccupancyGrid(np.zeros((6, 4), dtype=bool), 0.5, (1.0, 2.0)))
    assert not grid.same_geometry(OccupancyGrid(np.zeros((4, 6), dtype=bool), 0.25, (1.0, 2.0)))
    assert not grid.same_geometry(OccupancyGrid(np.zeros((4, 6), dtype=bool), 0.5, (1.0, 2.5)))
