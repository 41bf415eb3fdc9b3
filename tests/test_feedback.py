"""Measured feedback (docs/decisions.md, "measured feedback is a hard-EM refit"): the refit
estimate against brute force, and ``feedback: measured`` on a deliberately lagging swarm."""

from __future__ import annotations

import numpy as np
import pytest

from adoc_cvx.config import config_to_dict, load_config
from adoc_cvx.methods import ADOCMethod
from adoc_cvx.ot import GMM
from adoc_cvx.planning.estimation import refit_mixture
from adoc_cvx.sim import simulate


def test_refit_matches_a_brute_force_hard_em_step() -> None:
    rng = np.random.default_rng(3)
    reference = GMM(
        [0.5, 0.3, 0.2],
        [[0.0, 0.0], [3.0, 0.0], [9.0, 9.0]],  # nobody near the third component
        [np.eye(2) * 0.5, np.diag([0.3, 0.8]), np.eye(2)],
    )
    positions = np.vstack(
        [rng.normal([0.4, 0.2], 0.5, (40, 2)), rng.normal([3.2, 0.1], 0.4, (25, 2))]
    )
    c = 5.0
    fit = refit_mixture(positions, reference, prior_count=c)
    # brute force: each robot's most likely component, one robot at a time
    score = np.array(
        [
            [
                np.log(w)
                - 0.5 * np.log(np.linalg.det(s))
                - 0.5 * (x - m) @ np.linalg.inv(s) @ (x - m)
                for w, m, s in zip(
                    reference.weights, reference.means, reference.covariances, strict=True
                )
            ]
            for x in positions
        ]
    )
    owner = score.argmax(axis=1)
    used = np.unique(owner)
    assert fit.n_components == used.size == 2
    for i, k in enumerate(used):
        pts = positions[owner == k]
        assert fit.weights[i] == pytest.approx(len(pts) / len(positions))
        np.testing.assert_allclose(fit.means[i], pts.mean(axis=0))
        scatter = (pts - pts.mean(axis=0)).T @ (pts - pts.mean(axis=0))
        expected = (scatter + c * reference.covariances[k]) / (len(pts) + c)
        np.testing.assert_allclose(fit.covariances[i], expected)


def test_a_single_robot_keeps_a_proper_covariance() -> None:
    reference = GMM([1.0], [[1.0, 1.0]], [np.eye(2) * 0.4])
    fit = refit_mixture(np.array([[1.2, 0.9]]), reference, prior_count=5.0)
    np.testing.assert_allclose(fit.covariances[0], reference.covariances[0] * 5 / 6)
    np.testing.assert_allclose(fit.means[0], [1.2, 0.9])


def _slow_small(feedback: str, law: str = "transport") -> dict:
    data = config_to_dict(load_config("small"))
    data["control"]["law"] = law
    data["robots"]["speed"] = 3.0  # the plan moves D = 0.05 km per step = 5 km/h: robots lag
    data["planner"]["feedback"] = feedback
    return load_config(data)


@pytest.mark.parametrize(
    "law",
    [
        "apf-assisted",
        pytest.param(
            "transport",
            marks=pytest.mark.xfail(
                strict=True,
                reason="known gap: under the transport law planned feedback already tracks "
                "the lagging swarm (179 steps) and measured feedback takes 231 (> 1.1 x)",
            ),
        ),
    ],
)
def test_measured_feedback_converges_with_a_lagging_swarm(law: str) -> None:
    """Robots at 3 km/h behind a plan paced for 5 km/h: measured feedback replans from where
    they are and succeeds no later than 1.1 x the planned-feedback run (apf-assisted: measured
    260 vs 297 steps), and it did replan from the measurement."""
    planned = simulate(_slow_small("planned", law), ADOCMethod)
    measured = simulate(_slow_small("measured", law), ADOCMethod)
    assert planned.success and measured.success
    assert measured.metrics["steps"] <= 1.1 * planned.metrics["steps"]
    assert measured.replan_records != planned.replan_records
