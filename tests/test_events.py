"""A world that changes: ``obstacles.events`` validation, the mapper re-labelling what it
re-observes, the planner replanning after an event, trapped robots and the per-frame truth of
the collision metrics (docs/decisions.md, "A world that changes")."""

from __future__ import annotations

import numpy as np
import pytest

from adoc_cvx.config import config_to_dict, load_config
from adoc_cvx.exceptions import ConfigError
from adoc_cvx.mapping import make_mapper
from adoc_cvx.methods import ADOCMethod
from adoc_cvx.sim import simulate
from adoc_cvx.sim.metrics import summarize
from adoc_cvx.world import ChangingWorld, ObstacleEvent, Rect, Region, rasterize

DOOR = {"rect": [3.75, 1.5, 4.25, 4.5]}  # closes the gap of `small`
CIRCLE = {"circle": [5.6, 3.0, 0.4]}  # in small's truth


def _small(events, **time) -> dict:
    data = config_to_dict(load_config("small"))
    data["obstacles"]["events"] = events
    data["time"].update(time)
    return data


def _problems(data) -> dict[str, str]:
    with pytest.raises(ConfigError) as info:
        load_config(data)
    return dict(info.value.problems)


@pytest.mark.parametrize(
    ("events", "path", "message"),
    [
        ([{"step": 5, "add": [{"square": [1, 1, 1]}]}], "obstacles.events[0].add[0]", "unknown"),
        ([{"step": 5, "remove": [DOOR]}], "obstacles.events[0].remove[0]", "not present"),
        ([{"step": 0, "add": [DOOR]}], "obstacles.events[0].step", "within [1, time.max_steps"),
        ([{"step": 401, "add": [DOOR]}], "obstacles.events[0].step", "time.max_steps = 400"),
        ({"step": 5, "add": [DOOR]}, "obstacles.events", "valid list"),
        ([{"step": 5, "add": DOOR}], "obstacles.events[0].add", "valid list"),
        ([{"step": 5}], "obstacles.events[0]", "add or remove at least one"),
        ([{"add": [DOOR]}], "obstacles.events[0].step", "required"),
        ([{"step": 5, "add": [{"rect": [3, 1, 9, 2]}]}], "obstacles.events[0].add[0]", "inside"),
        ([{"step": 5, "added": [DOOR]}], "obstacles.events[0].added", "unknown key"),
    ],
)
def test_each_bad_event_is_named_with_its_rule(events, path, message) -> None:
    problems = _problems(_small(events))
    # a shape's own problems name its kind too: "obstacles.events[0].add[0] (rect)"
    found = [text for where, text in problems.items() if where.split(" (")[0] == path]
    assert found, problems
    assert message in found[0]


def test_removal_must_follow_the_addition_in_step_order() -> None:
    later = [{"step": 9, "add": [DOOR]}, {"step": 5, "remove": [DOOR]}]
    problems = _problems(_small(later))
    assert "step 5" in problems["obstacles.events[1].remove[0]"]
    # removing a truth shape, then an added one, is valid; so is a removal at the same step
    # later in the list; the dict form round-trips
    ok = [
        {"step": 3, "remove": [CIRCLE]},
        {"step": 5, "add": [DOOR]},
        {"step": 5, "remove": [DOOR]},
    ]
    cfg = load_config(_small(ok))
    assert [ev.step for ev in cfg.obstacles.events] == [3, 5, 5]
    assert load_config(config_to_dict(cfg)) == cfg
    # a shape removed twice is absent the second time
    twice = [{"step": 3, "remove": [CIRCLE]}, {"step": 4, "remove": [CIRCLE]}]
    assert "obstacles.events[1].remove[0]" in _problems(_small(twice))


def test_changing_world_applies_events_and_reports_the_changed_cells() -> None:
    region = Region(4.0, 4.0)
    block = Rect(1.0, 1.0, 2.0, 2.0)
    world = ChangingWorld([], [ObstacleEvent(3, add=(block,))], region, 0.1)
    assert world.advance(2) is None
    changed = world.advance(3)
    assert np.array_equal(changed, rasterize([block], region, 0.1).occupied)
    assert world.covered(np.array([[1.5, 1.5], [3.0, 3.0]])).tolist() == [True, False]
    # an event that removes and re-adds the same shape changes no cell
    world = ChangingWorld([block], [ObstacleEvent(1, add=(block,), remove=(block,))], region, 0.1)
    assert world.advance(1) is None and world.n_events_applied == 1


@pytest.mark.parametrize("kind", ["hilbert", "grid"])
def test_mapper_forgets_a_removed_obstacle_and_learns_an_added_one(kind) -> None:
    """Robots parked next to a block: the block vanishes (the map clears it once re-sensed)
    and another appears (the map learns it); a cell changed back is not re-learnt."""
    region = Region(4.0, 4.0)
    res = 0.1
    old_block, new_block = Rect(1.6, 1.0, 2.4, 1.6), Rect(1.6, 2.4, 2.4, 3.0)
    truth0 = rasterize([old_block], region, res)
    truth1 = rasterize([new_block], region, res)
    prior = rasterize([], region, res)
    robots = np.array([[1.0, 2.0], [3.0, 2.0], [2.0, 2.0]])
    mapper = make_mapper(kind, truth=truth0, prior=prior, sensor_radius=1.5)
    for _ in range(3):
        mapper.update(robots)
    sensed = mapper.observed_mask()
    assert (mapper.obstacle_map().occupied == truth0.occupied)[sensed].mean() > 0.97
    assert mapper.obstacle_map().occupied[truth0.occupied].mean() > 0.9

    mapper.set_truth(truth1)
    # the grid mapper's log-odds need a few observations; the Hilbert map flips at once
    updates = [mapper.update(robots) for _ in range(3)]
    m = mapper.obstacle_map().occupied
    assert updates[0].changed or kind == "grid"
    boxes = np.array([u.bbox for u in updates if u.changed])
    x0, y0 = boxes[:, :2].min(axis=0)
    x1, y1 = boxes[:, 2:].max(axis=0)  # the reported boxes cover cells of both blocks
    assert x0 <= 1.6 and x1 >= 2.4 and y0 <= 1.1 and y1 >= 2.9
    assert m[truth0.occupied].mean() < 0.05  # the removed block is forgotten
    assert m[truth1.occupied].mean() > 0.9  # the added block is learnt
    agree = (m == truth1.occupied)[sensed]
    assert agree.mean() > 0.97


def test_hilbert_mapper_does_not_retrain_without_a_change() -> None:
    region = Region(4.0, 4.0)
    truth = rasterize([Rect(1.6, 1.0, 2.4, 1.6)], region, 0.1)
    mapper = make_mapper(
        "hilbert", truth=truth, prior=rasterize([], region, 0.1), sensor_radius=1.5
    )
    robots = np.array([[2.0, 2.0]])
    mapper.update(robots)
    weights = mapper._weights.copy()
    mapper.set_truth(truth)  # the same truth: nothing is stale
    assert not mapper.update(robots).changed
    assert np.array_equal(weights, mapper._weights)


def test_door_closing_triggers_a_map_change_replan_on_the_new_map() -> None:
    """The gap of `small` closes at step 40 while the swarm is on its way: the mapper reports
    the change, the planner replans at once with reason "map_change" on a map that holds the
    door, and the goal is reported unreachable (the only route is shut)."""
    data = _small([{"step": 40, "add": [DOOR]}])
    cfg = load_config(data)
    result = simulate(cfg, ADOCMethod)
    reasons = {r.step: r.reason for r in result.replan_records}
    assert result.status == "unreachable"
    assert reasons.get(40) == "map_change" or max(reasons) <= 45
    door = rasterize([Rect(3.75, 1.5, 4.25, 4.5)], cfg.region, cfg.mapping.resolution)
    last_map = result.map_snapshots[-1][1].occupied
    assert last_map[door.occupied].mean() > 0.5
    assert result.metrics["obstacle_events"] == 1


def test_robots_an_added_shape_covers_are_trapped_and_excluded() -> None:
    """A block dropped on the start of part of the swarm traps those robots: they stop, are
    counted in ``trapped_robots`` and left out of success, D-bar and collisions."""
    block = {"rect": [0.5, 3.0, 2.0, 5.0]}  # covers the upper start component
    cfg = load_config(_small([{"step": 1, "add": [block]}], max_steps=400))
    result = simulate(cfg, ADOCMethod)
    m = result.metrics
    frame1 = result.positions[1]
    block_grid = rasterize([Rect(0.5, 3.0, 2.0, 5.0)], cfg.region, cfg.mapping.resolution)
    covered = block_grid.is_occupied(frame1)
    assert m["trapped_robots"] == int(covered.sum()) > 0
    assert np.array_equal(result.positions[-1][covered], frame1[covered])  # they stay put
    # the trapped robots' (T - 1) robot-steps inside the block are not counted
    assert m["obstacle_collisions"] < m["steps"] - 1
    free = result.positions[:, ~covered]
    d_free = float(np.linalg.norm(np.diff(free, axis=0), axis=2).sum(axis=0).mean())
    assert m["mean_distance_km"] == pytest.approx(d_free)
    assert m["n_robots"] == 60


def test_collisions_are_counted_against_the_truth_of_their_frame() -> None:
    region = Region(4.0, 4.0)
    empty = rasterize([], region, 0.1)
    block = rasterize([Rect(1.0, 1.0, 2.0, 2.0)], region, 0.1)
    traj = np.tile(np.array([[[1.5, 1.5]]]), (6, 1, 1))  # one robot standing in the block
    static = summarize(traj, dt=0.01, truth=block, goal=load_config("small").goal)
    changed = summarize(
        traj, dt=0.01, truth=empty, goal=load_config("small").goal, truth_changes=[(3, block)]
    )
    assert static["obstacle_collisions"] == 5
    assert changed["obstacle_collisions"] == 3  # frames 3, 4, 5
    assert changed["swept_collisions"] == 3
