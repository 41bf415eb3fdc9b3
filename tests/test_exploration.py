"""Prior obstacles are beliefs: the mapper's sensed/belief-only bookkeeping, the planner's
exploration through belief-only walls, and "unreachable" right both ways."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import ndimage
from scipy.special import expit

from adoc_cvx.api import run
from adoc_cvx.config import config_to_dict, load_config
from adoc_cvx.exceptions import ConfigError, ParameterError, UnreachableGoalError
from adoc_cvx.mapping import GridMapperParams, HilbertParams, MapUpdate, make_mapper
from adoc_cvx.ot import GMM
from adoc_cvx.planning import ADOCPlanner, PlannerParams, Roadmap, collocation_components
from adoc_cvx.planning.exploration import sensed_map
from adoc_cvx.world import OccupancyGrid, Rect, Region, rasterize

RES = 0.1


def _grid(rects: list[tuple[float, float, float, float]], w: float = 4.0, h: float = 2.0):
    return rasterize([Rect(*r) for r in rects], Region(w, h), RES)


@pytest.mark.parametrize("kind", ["hilbert", "grid"])
def test_prior_cells_stay_belief_only_until_sensed(kind: str) -> None:
    # two prior blocks, 1.4 km apart: the left one is free in truth, the right one occupied
    prior = _grid([(0.5, 0.5, 1.0, 1.5), (2.5, 0.5, 3.0, 1.5)])
    truth = _grid([(2.5, 0.5, 3.0, 1.5)])
    mapper = make_mapper(kind, truth=truth, prior=prior, sensor_radius=0.6)
    assert not mapper.sensed_mask().any()
    np.testing.assert_array_equal(mapper.belief_only_mask(), prior.occupied)
    left, right = prior.occupied.copy(), prior.occupied.copy()
    left[:, 20:] = False
    right[:, :20] = False

    update = mapper.update(np.array([[0.75, 1.0]]))  # senses the left block only
    sensed = mapper.sensed_mask()
    assert sensed[left].all() and not sensed[right].any()
    m = mapper.obstacle_map().occupied
    assert not m[left].any()  # sensing free cleared it
    np.testing.assert_array_equal(mapper.belief_only_mask(), right)  # right: still belief
    np.testing.assert_array_equal(update.belief_only.occupied, right)

    mapper.update(np.array([[2.75, 1.0]]))  # now the right block
    m = mapper.obstacle_map().occupied
    assert m[right].all() and mapper.sensed_mask()[right].all()  # sensed-occupied
    assert not mapper.belief_only_mask().any()


def test_prior_confidence_scales_the_prior_logit() -> None:
    prior = _grid([(0.5, 0.5, 1.0, 1.5)])
    for kind in ("hilbert", "grid"):
        mapper = make_mapper(
            kind, truth=prior, prior=prior, sensor_radius=0.5, prior_confidence=0.25
        )
        h = mapper.occupancy_probability()  # nothing sensed: the prior, exactly
        np.testing.assert_allclose(h[prior.occupied], expit(0.25 * 2.0))
        np.testing.assert_allclose(h[~prior.occupied], expit(-0.25 * 2.0))
        assert mapper.update(np.zeros((0, 2))).prior_confidence == 0.25


@pytest.mark.parametrize("bad", [0.0, 1.5, -1.0])
def test_prior_confidence_outside_unit_interval_is_rejected(bad: float) -> None:
    for cls in (HilbertParams, GridMapperParams):
        with pytest.raises(ParameterError, match="prior_confidence"):
            cls(prior_confidence=bad)
    doc = config_to_dict(load_config("small"))
    doc["mapping"]["options"] = {"prior_confidence": bad}
    with pytest.raises(ConfigError, match=r"mapping\.options\.prior_confidence.*\(0, 1\]"):
        load_config(doc)


# --- the planner --------------------------------------------------------------------------

W, H = 8.0, 6.0
WALL = (3.75, 0.0, 4.25, 6.0)  # closes the region from bottom to top


def _planner(goal: GMM) -> ADOCPlanner:
    params = PlannerParams(d_th=2.5, solver="emd")
    means, covs = collocation_components(W, H, spacing=1.0, covariance=0.3 * np.eye(2))
    return ADOCPlanner(Roadmap(means, covs, goal, params), goal, params)


def _scene() -> tuple[GMM, GMM, OccupancyGrid]:
    start = GMM([1.0], [[1.5, 2.5]], [0.3 * np.eye(2)])
    goal = GMM([1.0], [[6.5, 3.5]], [0.2 * np.eye(2)])
    return start, goal, rasterize([Rect(*WALL)], Region(W, H), RES)


def _update(belief: OccupancyGrid, confidence: float = 1.0) -> MapUpdate:
    return MapUpdate(False, None, 0, belief, confidence)


def test_planner_explores_through_a_belief_only_wall() -> None:
    start, goal, wall = _scene()
    planner = _planner(goal)
    planner.reset(start, wall)
    with pytest.raises(UnreachableGoalError):  # no belief information: cut off
        planner.next_target(wall)
    planner.reset(start, wall)
    xs = [planner.next_target(wall, _update(wall)).means[:, 0].max() for _ in range(400)]
    assert planner.records[0].exploring
    assert max(xs) > 4.5  # the planned PDF crosses the wall it has never seen
    assert planner.finished  # and it reached the goal beyond the wall


def test_planner_reports_a_sensed_enclosure_naming_the_component() -> None:
    start, goal, wall = _scene()
    planner = _planner(goal)
    planner.reset(start, wall)
    empty = OccupancyGrid(np.zeros(wall.shape, dtype=bool), RES)
    with pytest.raises(UnreachableGoalError, match=r"goal component\(s\) 0 .*sensed obstacles"):
        planner.next_target(wall, _update(empty))  # the wall was sensed: truly cut off
    # half the wall sensed, half belief: still explorable through the belief half
    half = wall.occupied.copy()
    half[: half.shape[0] // 2] = False
    planner.reset(start, wall)
    planner.next_target(wall, _update(OccupancyGrid(half, RES)))
    assert planner.records[-1].exploring


def test_exploration_costs_equal_sensed_costs_plus_weighted_belief_masses() -> None:
    start, goal, wall = _scene()
    belief = wall.occupied.copy()
    belief[:30] = False  # the lower 3 km of the wall were sensed
    belief_grid = OccupancyGrid(belief, RES)
    sensed = sensed_map(wall, belief_grid)
    roadmap = _planner(goal).roadmap
    roadmap.update_costs(sensed)
    plain = roadmap.edge_costs.copy()
    roadmap.set_belief(belief_grid, 0.4)
    explored = roadmap.edge_costs.copy()
    # exactly linear: the term is 0.4 x the obstacle costs of a roadmap on the belief cells
    free = dataclasses.replace(roadmap.params, block_occupied_paths=False)
    means, covs = collocation_components(W, H, spacing=1.0, covariance=0.3 * np.eye(2))
    on_belief = Roadmap(means, covs, goal, free)
    on_belief.update_costs(belief_grid)
    term = on_belief.edge_costs - on_belief.transport_term(on_belief.edge_w2_squared)
    finite = np.isfinite(plain)
    np.testing.assert_allclose(explored[finite] - plain[finite], 0.4 * term[finite], atol=1e-9)
    roadmap.set_belief(None)
    np.testing.assert_array_equal(roadmap.edge_costs, plain)


# --- unreachable, both ways (simulations on 8 x 6 km maps) -------------------------------


def _small(truth: list, prior: list, steps: int) -> dict:
    doc = config_to_dict(load_config("small"))
    doc["obstacles"] = {
        "truth": [{"rect": list(r)} for r in truth],
        "prior": [{"rect": list(r)} for r in prior],
    }
    doc["time"]["max_steps"] = steps
    doc["planner"]["solver"] = "emd"
    return doc


RING = [
    (5.0, 0.8, 5.25, 2.8),
    (6.75, 0.8, 7.0, 2.8),
    (5.25, 0.8, 6.75, 1.05),
    (5.25, 2.55, 6.75, 2.8),
]
SMALL_WALL = [(3.75, 0.0, 4.25, 1.5), (3.75, 4.5, 4.25, 6.0)]


@pytest.mark.parametrize(
    "law",
    [
        "apf-assisted",
        "transport",
    ],
)
def test_goal_enclosed_in_truth_ends_unreachable_soon_after_the_ring_is_sensed(law) -> None:
    doc = _small(SMALL_WALL + RING, SMALL_WALL, 600)
    doc.setdefault("control", {})["law"] = law
    # the log-odds grid infers nothing beyond the sensed cells: the ring is closed in m_k only
    # once every cell of it was sensed
    doc["mapping"] = {"kind": "grid", "resolution": RES, "options": {}}
    doc["goal"]["means"][0] = [6.0, 1.8]  # inside the ring, 1 km from the region's border
    result = run(load_config(doc), method="adoc")
    assert result.status == "unreachable"
    assert "goal component(s) 0 " in result.message and "sensed obstacles" in result.message
    # brute force: the first step at which the SENSED obstacles alone cut the goal's cell
    # off from the robots' start (8-connected free cells), replaying the sensing
    cfg = load_config(doc)
    truth = rasterize(cfg.obstacles.truth, cfg.region, RES)
    prior = rasterize(cfg.obstacles.prior, cfg.region, RES)
    mapper = make_mapper("grid", truth=truth, prior=prior, sensor_radius=cfg.sensor.radius)
    (g_row,), (g_col,), _ = truth.cell_index(cfg.goal.means[:1])
    (s_row,), (s_col,), _ = truth.cell_index(cfg.initial.means[:1])
    enclosed_at = None
    for k, frame in enumerate(result.positions):
        mapper.update(frame)
        labels, _ = ndimage.label(~(mapper.sensed_mask() & truth.occupied), np.ones((3, 3)))
        if labels[g_row, g_col] != labels[s_row, s_col]:
            enclosed_at = k
            break
    end = result.positions.shape[0] - 1
    assert enclosed_at is not None and enclosed_at <= end <= enclosed_at + 100


def test_wrong_prior_wall_never_ends_unreachable() -> None:
    # truth: the only gap is at y 4.5-5.5, beyond the sensor's 1 km from the gap the prior
    # shows at y 1-2.5 (closed in truth), so the swarm is cut off there and must explore
    truth = [(3.75, 0.0, 4.25, 4.5), (3.75, 5.5, 4.25, 6.0)]
    prior = [(3.75, 0.0, 4.25, 1.0), (3.75, 2.5, 4.25, 6.0)]
    doc = _small(truth, prior, 600)
    doc["planner"]["scout_fraction"] = 0.0  # no scouts: the swarm finds out at the gap
    alone = run(load_config(doc), method="adoc")
    assert alone.status == "success", alone.message
    assert any(r.exploring for r in alone.replan_records)
    # with scouts (the default) a scout looks at the wall on the straight way first and
    # finds the real gap before the swarm reaches the believed one: no exploration stage,
    # and a shorter run (decision "scouts look at the believed obstacles ...")
    scouted = run(load_config(_small(truth, prior, 600)), method="adoc")
    assert scouted.status == "success", scouted.message
    assert not any(r.exploring for r in scouted.replan_records)
    assert scouted.metrics["steps"] < alone.metrics["steps"]
    assert scouted.metrics["mean_distance_km"] < alone.metrics["mean_distance_km"]
