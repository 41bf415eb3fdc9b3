"""Tests for delay pricing (``control.delay_levels``, adoc_cvx/control/delays.py): the
observation and its average by hand, the priced fields against a shortest path computed from
the definition with networkx, a queue that sends the next robot through the other gap, and a
run without bodies that prices nothing."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from adoc_cvx.config import config_to_dict, load_config, with_overrides
from adoc_cvx.control import APFParams, TrackingParams, TransportController
from adoc_cvx.control.delays import (
    DELAY_CAP,
    QUEUE_WINDOW,
    DelayMap,
    QueueWatch,
    achieved_fractions,
)
from adoc_cvx.control.geodesic_fields import GeodesicFields
from adoc_cvx.exceptions import ConfigError
from adoc_cvx.ot import GMM
from adoc_cvx.world import OccupancyGrid


def test_achieved_fractions_and_the_delay_average_by_hand() -> None:
    """Robots 0-2 in cell 0 achieve 1, 0.5 and nothing (counted as 1 / DELAY_CAP) of their
    steps; robot 3 was sent no step and is not observed. Slowness 3 / (1 + 0.5 + 0.1) - 1 =
    0.875 crossing times, averaged at rate 0.2: priced at level 0.5 from the fourth step on
    (0.875 (1 - 0.8^4) = 0.517), and back to 0 one step after the queue left; a cell whose
    robots move freely is never priced."""
    previous = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    sent = previous + [[0.1, 0.0], [0.0, 0.2], [0.1, 0.1], [0.0, 0.0]]
    now = previous + [[0.1, 0.0], [0.0, 0.1], [0.0, 0.0], [0.0, 0.0]]
    moved, fraction = achieved_fractions(previous, sent, now)
    np.testing.assert_array_equal(moved, [True, True, True, False])
    np.testing.assert_allclose(fraction, [1.0, 0.5, 1.0 / DELAY_CAP])
    delays = DelayMap(0.5, 0.2)
    slowness = 3 / (1 + 0.5 + 0.1) - 1
    for k in range(1, 5):
        levels = delays.observe(np.array([0, 0, 0]), fraction, 4)
        np.testing.assert_allclose(delays.delay[0], slowness * (1 - 0.8**k))
        assert levels[0] == (0.5 if k == 4 else 0.0)
        np.testing.assert_array_equal(levels[1:], 0.0)
    # the queue is gone: cell 0 decays (0.517 * 0.8 < 0.5); cell 1's robots move freely
    levels = delays.observe(np.array([1, 1]), np.array([1.0, 1.0]), 4)
    np.testing.assert_allclose(delays.delay, [0.8 * slowness * (1 - 0.8**4), 0, 0, 0])
    np.testing.assert_array_equal(levels, 0.0)
    assert delays.observe(np.array([2]), np.array([1.0]), 9).shape == (9,)  # a new grid
    np.testing.assert_array_equal(delays.delay, 0.0)
    with pytest.raises(ValueError, match="levels must be > 0"):
        DelayMap(0.0, 0.2)
    with pytest.raises(ValueError, match=r"rate must be in \(0, 1\]"):
        DelayMap(0.5, 1.5)


def _grid_with_a_wall() -> OccupancyGrid:
    """4 x 3 km at 0.25 km cells: a wall at x in [1.5, 2] with gaps at y in [0, 0.5] and
    [2, 2.5]."""
    occ = np.zeros((12, 16), bool)
    occ[:, 6:8] = True
    occ[0:2, 6:8] = False
    occ[8:10, 6:8] = False
    return OccupancyGrid(occ, 0.25)


def test_priced_fields_are_the_shortest_paths_of_the_priced_costs() -> None:
    """After ``price``, every distance equals networkx's Dijkstra on the 8-connected free
    cells (no corner cutting) with edge weight = centre distance x the mean over its ends of
    (soft-clearance factor) x (1 + delay); ``price`` of zeros restores the plain fields."""
    grid = _grid_with_a_wall()
    fields = GeodesicFields(0.25, 0.3)
    fields.update(grid)
    plain = fields.fields(np.array([5])).copy()
    delay = np.zeros(grid.occupied.size)
    delay[[8 * 16 + 6, 8 * 16 + 7, 9 * 16 + 6]] = [4.0, 1.5, 0.5]  # in the upper gap
    assert fields.price(delay)
    assert not fields.price(delay.copy())  # the same prices: the rows are kept
    priced = fields.fields(np.array([5, 40]))
    blocked = grid.occupied
    near = grid.closer_than(0.3).ravel()
    factor = (1.0 + 4.0 * near) * (1.0 + delay)
    graph = nx.Graph()
    cy, cx = blocked.shape
    for r in range(cy):
        for c in range(cx):
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                r2, c2 = r + dr, c + dc
                if not (0 <= r2 < cy and 0 <= c2 < cx) or blocked[r, c] or blocked[r2, c2]:
                    continue
                if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                    continue
                a, b = r * cx + c, r2 * cx + c2
                weight = 0.25 * np.hypot(dr, dc) * 0.5 * (factor[a] + factor[b])
                graph.add_edge(a, b, weight=weight)
    for row, source in zip(priced, (5, 40), strict=True):
        expected = np.full(blocked.size, np.inf)
        for cell, d in nx.single_source_dijkstra_path_length(graph, source).items():
            expected[cell] = d
        np.testing.assert_allclose(row, expected, rtol=1e-12)
    assert fields.price(np.zeros_like(delay))
    np.testing.assert_array_equal(fields.fields(np.array([5])), plain)


def _two_gaps() -> OccupancyGrid:
    """10 x 10 km at 0.05 km: a wall at x in [4.5, 5.5] with gaps at y in [6, 7] (A) and
    [2, 3] (B)."""
    res = 0.05
    occ = np.zeros((200, 200), bool)
    xs = (np.arange(200) + 0.5) * res
    ys = (np.arange(200) + 0.5) * res
    wall = (xs > 4.5) & (xs < 5.5)
    gaps = ((ys > 6) & (ys < 7)) | ((ys > 2) & (ys < 3))
    occ[np.ix_(~gaps, wall)] = True
    return OccupancyGrid(occ, res)


@pytest.mark.parametrize("levels", [0.5, 0.0])
def test_a_queue_in_one_gap_sends_the_next_robot_through_the_other(levels: float) -> None:
    """A robot at (3, 4.5) heads for (8, 6.5) beyond a wall: through gap A (5.7 km) rather
    than gap B (7.4 km). Sixteen robots fill gap A, one per coarse cell, and stay where they
    are while the law sends them on (a queue held by the safety layer). With pricing, after
    a few steps the fields price gap A's cells and the robot turns toward gap B; with
    ``delay_levels`` 0 it keeps heading for gap A."""
    grid = _two_gaps()
    cells = (np.arange(4) + 0.5) * 0.25
    queue = np.array([[4.5 + x, 6.0 + y] for x in cells for y in cells])
    p = np.vstack([[[3.0, 4.5]], queue])
    goal = GMM([1.0], [[8.0, 6.5]], [0.01 * np.eye(2)])
    law = TransportController(APFParams(), TrackingParams(delay_levels=levels, delay_trigger=0))
    first = law.step(p, grid, target_pdf=goal)
    assert first.velocities[0, 1] > 0  # toward gap A
    for _ in range(5):
        out = law.step(p, grid, target_pdf=goal)  # nobody moved: all held back
    if levels:
        assert law.n_repricings >= 1
        assert out.velocities[0, 1] < 0  # toward gap B
    else:
        assert law.n_repricings == 0
        np.testing.assert_array_equal(out.velocities[0], first.velocities[0])


def test_without_bodies_nothing_is_priced() -> None:
    """The safety layer shortens no step when the robots have no bodies, so a run with delay
    pricing moves every robot as one without it; with bodies (10 m) it does not."""
    from adoc_cvx.api import run_config

    raw = config_to_dict(with_overrides(load_config("small"), seed=3, method="adoc"))
    for radius, same in ((0.0, True), (0.01, False)):
        raw["robots"]["radius"] = radius
        runs = []
        for levels in (0.5, 0.0):
            raw["control"]["delay_levels"] = levels
            raw["control"]["delay_trigger"] = 0.0  # from the first step
            runs.append(run_config(load_config(raw)).positions)
        assert (runs[0].shape == runs[1].shape and np.array_equal(runs[0], runs[1])) is same


@pytest.mark.parametrize(("trigger", "starts"), [(0.99, 99), (0.995, 100), (1.0, None)])
def test_pricing_starts_when_the_held_back_share_over_the_window_reaches_the_trigger(
    trigger: float, starts: int | None
) -> None:
    """The queue of the two-gap test, held for good: every robot is held back from the second
    step on (share 1; 0 at the first, when no step was sent). The mean over the last
    QUEUE_WINDOW = 100 steps is 0.99 at step 99 and 1 from step 100, so pricing starts at 99
    for a trigger of 0.99, at 100 for 0.995, and not within 100 steps for 1; before it the
    law moves every robot as the law without pricing, and turns the robot to gap B after."""
    from adoc_cvx.control.delays import QUEUE_WINDOW

    assert QUEUE_WINDOW == 100
    grid = _two_gaps()
    cells = (np.arange(4) + 0.5) * 0.25
    p = np.vstack([[[3.0, 4.5]], [[4.5 + x, 6.0 + y] for x in cells for y in cells]])
    goal = GMM([1.0], [[8.0, 6.5]], [0.01 * np.eye(2)])
    law = TransportController(APFParams(), TrackingParams(delay_trigger=trigger))
    plain = TransportController(APFParams(), TrackingParams(delay_levels=0.0))
    for step in range(QUEUE_WINDOW + 8 if starts else QUEUE_WINDOW):
        out, ref = law.step(p, grid, target_pdf=goal), plain.step(p, grid, target_pdf=goal)
        if starts is None or step < starts:
            assert law.pricing_from is None and law.n_repricings == 0
            np.testing.assert_array_equal(out.new_positions, ref.new_positions)
        else:
            assert law.pricing_from == starts
        # the peak of the window means, kept with pricing off too (where it never starts)
        expected = None if step < 99 else 0.99 if step == 99 else 1.0
        for watched in (law, plain):
            if expected is None:
                assert watched.queue.peak is None
            else:
                assert watched.queue.peak == pytest.approx(expected)
        assert plain.pricing_from is None
    if starts is not None:
        assert law.n_repricings >= 1
        assert out.velocities[0, 1] < 0 < ref.velocities[0, 1]  # gap B, against gap A


@pytest.mark.parametrize("trigger", [None, 0.3, 0.55])
def test_queue_watch_against_every_window_mean(trigger: float | None) -> None:
    """The peak is the largest mean over QUEUE_WINDOW consecutive steps of the held-back
    shares, and pricing starts at the last step of the first window whose mean reaches the
    trigger (never without one), for shares that rise, fall and rise again."""
    rng = np.random.default_rng(7)
    steps = 3 * QUEUE_WINDOW + 17
    level = 0.5 + 0.45 * np.sin(np.linspace(0.0, 3 * np.pi, steps))
    held = [rng.random(40 + k % 9) < level[k] for k in range(steps)]
    shares = np.array([h.mean() for h in held])
    means = np.convolve(shares, np.ones(QUEUE_WINDOW) / QUEUE_WINDOW, mode="valid")
    watch = QueueWatch(trigger)
    for k, h in enumerate(held):
        watch.record(h)
        if k < QUEUE_WINDOW - 1:
            assert watch.peak is None
        else:
            assert watch.peak == pytest.approx(means[: k - QUEUE_WINDOW + 2].max(), abs=1e-12)
    reached = np.flatnonzero(means >= trigger) if trigger is not None else []
    assert watch.started == (int(reached[0]) + QUEUE_WINDOW - 1 if len(reached) else None)
    assert trigger is None or 0 < len(reached) < means.size  # the trigger is met, not at once


def test_a_run_reports_the_peak_its_trigger_is_compared_with() -> None:
    """``metrics.json``'s ``held_back_peak_share`` of a run with pricing off is what the
    trigger sees: a trigger just below it starts pricing (``delay_pricing_from_step``), one
    just above does not and moves every robot as the run without pricing. The APF reports
    neither."""
    from adoc_cvx.api import run_config

    raw = config_to_dict(with_overrides(load_config("small"), seed=0, method="adoc"))
    raw["control"]["delay_levels"] = 0.0
    off = run_config(load_config(raw))
    peak = off.metrics["held_back_peak_share"]
    assert off.metrics["delay_pricing_from_step"] is None and 0 < peak < 1
    raw["control"]["delay_levels"] = 0.5
    runs = {}
    for factor in (0.999, 1.001):
        raw["control"]["delay_trigger"] = factor * peak
        runs[factor] = run_config(load_config(raw))
    assert runs[0.999].metrics["delay_pricing_from_step"] >= QUEUE_WINDOW - 1
    assert runs[1.001].metrics["delay_pricing_from_step"] is None
    np.testing.assert_array_equal(runs[1.001].positions, off.positions)
    assert runs[1.001].metrics["held_back_peak_share"] == peak
    raw["control"]["law"] = "apf"
    raw["time"]["max_steps"] = 120
    apf = run_config(load_config(raw)).metrics
    assert apf["held_back_peak_share"] is None and apf["delay_pricing_from_step"] is None


def test_delay_trigger_zero_prices_from_the_first_step_and_levels_zero_never() -> None:
    assert TransportController(APFParams(), TrackingParams(delay_trigger=0)).pricing_from == 0
    off = TrackingParams(delay_levels=0.0, delay_trigger=0)
    assert TransportController(APFParams(), off).pricing_from is None


def test_delay_trigger_is_validated_with_its_key() -> None:
    raw = config_to_dict(load_config("small"))
    raw["control"]["delay_trigger"] = 1.5
    with pytest.raises(ConfigError, match=r"control\.delay_trigger.*\[0, 1\]"):
        load_config(raw)


def test_delay_levels_is_validated_with_its_key() -> None:
    raw = config_to_dict(load_config("small"))
    raw["control"]["delay_levels"] = -1.0
    with pytest.raises(ConfigError, match="control.delay_levels"):
        load_config(raw)
