"""Shared builders for the small scenarios the end-to-end tests run."""

from __future__ import annotations

import copy


def diag_cov(v: float) -> list:
    """A diagonal 2 x 2 covariance v I as nested lists (YAML-like)."""
    return [[v, 0.0], [0.0, v]]


def free_scenario(name: str = "test", **top: object) -> dict:
    """An obstacle-free 6 x 4 km scenario: 30 robots from (1.5, 2) to (4.5, 2); keys given in
    ``top`` replace whole top-level sections."""
    data = {
        "name": name,
        "seed": 0,
        "region": {"width": 6.0, "height": 4.0},
        "robots": {"count": 30, "speed": 5.0},
        "time": {"dt": 0.01, "max_steps": 200},
        "initial": {"weights": [1.0], "means": [[1.5, 2.0]], "covariances": [diag_cov(0.2)]},
        "goal": {"weights": [1.0], "means": [[4.5, 2.0]], "covariances": [diag_cov(0.3)]},
        "mapping": {"kind": "hilbert", "resolution": 0.1},
        "planner": {
            "method": "adoc",
            "collocation": {"spacing": 1.0, "covariance": diag_cov(0.3)},
            "d_th": 2.5,
            "solver": "emd",
        },
        "output": {"figures": False},
    }
    data.update(copy.deepcopy(top))
    return data


def interrupt_at_call(monkeypatch, call: int) -> None:
    """Make the ``call``-th control step (of any law) raise KeyboardInterrupt (a Ctrl-C
    mid-run)."""
    from adoc_cvx.control import APFController, TransportController

    calls = {"n": 0}

    for cls in (APFController, TransportController):

        def step(self, *args, _original=cls.step, **kwargs):
            calls["n"] += 1
            if calls["n"] == call:
                raise KeyboardInterrupt
            return _original(self, *args, **kwargs)

        monkeypatch.setattr(cls, "step", step)
