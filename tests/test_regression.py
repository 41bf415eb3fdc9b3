"""Behaviour pin: the positions of every method on the built-in ``small`` scenario after a few
dozen steps.

Refactors must keep these positions. A change that alters behaviour on purpose regenerates
the pin in the same commit, knowingly::

    python tests/test_regression.py   # rewrites tests/data/regression_small.npz

The tolerance (1e-9 km, a micrometre) admits floating-point reassociation, nothing a robot
could feel; a changed rule moves robots by metres.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adoc_cvx.api import simulate
from adoc_cvx.config import config_to_dict, load_config

PIN = Path(__file__).parent / "data" / "regression_small.npz"
METHODS = ("adoc", "pdf-apf", "sapf", "spp")
STEPS = 60
FRAMES = (0, 10, 20, 40, 60)


def pinned_positions(method: str) -> np.ndarray:
    """Positions at ``FRAMES`` of ``method`` on ``small`` (seed 0, 60 steps), shape (5, N, 2)."""
    data = config_to_dict(load_config("small"))
    data["time"]["max_steps"] = STEPS
    data["planner"]["method"] = method
    data["output"]["figures"] = False
    result = simulate(load_config(data))
    return result.positions[list(FRAMES)]


@pytest.mark.parametrize("method", METHODS)
def test_positions_match_the_pin(method: str) -> None:
    pinned = np.load(PIN)[method]
    got = pinned_positions(method)
    assert got.shape == pinned.shape
    np.testing.assert_allclose(got, pinned, rtol=0.0, atol=1e-9)


def test_the_pin_moves_robots() -> None:
    """The pinned frames are not trivially equal (a frozen swarm would pin nothing)."""
    pinned = np.load(PIN)
    for method in METHODS:
        step = np.linalg.norm(pinned[method][-1] - pinned[method][0], axis=1)
        assert np.median(step) > 1.0, method  # 60 steps of 50 m: about 3 km in the open


if __name__ == "__main__":
    PIN.parent.mkdir(exist_ok=True)
    np.savez_compressed(PIN, **{m: pinned_positions(m) for m in METHODS})
    print(f"wrote {PIN}")
