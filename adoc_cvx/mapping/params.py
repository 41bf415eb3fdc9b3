"""The mappers' parameters: one frozen dataclass per mapper kind, with defaults and checks.

:data:`MAPPER_PARAMS` maps each kind of :func:`adoc_cvx.mapping.make_mapper` to its
dataclass; :data:`MAPPER_OPTIONS` (each kind's option names and defaults) is generated from
them. The YAML keys ``mapping.options.*`` are these fields.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from adoc_cvx.params import Checks, FrozenMapping

__all__ = ["HilbertParams", "GridMapperParams", "MAPPER_PARAMS", "MAPPER_OPTIONS"]


def _check_confidence(check: Checks) -> None:
    check.number("prior_confidence", rule="must lie in (0, 1]", test=lambda v: 0 < v <= 1)


@dataclass(frozen=True)
class HilbertParams:
    """Options of the Hilbert occupancy map (:class:`adoc_cvx.mapping.HilbertMapper`).

    Parameters
    ----------
    feature_spacing : float
        Inducing-point lattice spacing (km), > 0 and at most ``2 * cutoff * length_scale``
        (otherwise some cells would touch no feature).
    length_scale : float
        RBF length scale (km), > 0.
    cutoff : float
        Features are truncated beyond ``cutoff * length_scale`` along each axis, > 0.
    prior_logit : float
        Logit of the prior map (+ occupied, - free), > 0.
    prior_confidence : float
        How far the prior map is trusted, in (0, 1]: the offset is
        b(x) = +-``prior_confidence * prior_logit``, and the planner charges an obstacle known
        only from the prior (never sensed) with this weight instead of 1 when it explores
        (:mod:`adoc_cvx.planning.exploration`). Sensing overrides the prior either way.
    regularization : float
        lambda, the weights' Gaussian prior precision, > 0.
    newton_iterations : int
        Newton iterations per block and round at most, >= 1.
    newton_tol : float
        Stop when half the Newton decrement squared falls below this (nats), > 0.
    hessian_stride : int
        The Newton Hessian sums over every ``hessian_stride``-th cell along each axis (scaled
        up accordingly), >= 1; the loss and gradient always use every observed cell.
    max_block : int
        Blocks larger than this many features a side are split into tiles, >= 1.
    max_rounds : int
        Rounds of retraining cells a fit broke, per update, >= 1.

    Raises
    ------
    ParameterError
        Naming each rejected field (integral floats such as ``3.0`` count as integers).
    """

    feature_spacing: float = 0.25
    length_scale: float = 0.25
    cutoff: float = 3.0
    prior_logit: float = 2.0
    prior_confidence: float = 1.0
    regularization: float = 0.5
    newton_iterations: int = 8
    newton_tol: float = 5.0
    hessian_stride: int = 2
    max_block: int = 24
    max_rounds: int = 3

    def __post_init__(self) -> None:
        check = Checks(self)
        positive = ("feature_spacing", "length_scale", "cutoff", "prior_logit", "regularization")
        check.number(*positive, "newton_tol", rule="must be > 0", test=lambda v: v > 0)
        counts = ("newton_iterations", "hessian_stride", "max_block", "max_rounds")
        check.integer(*counts, rule="must be an integer >= 1", test=lambda v: v >= 1)
        _check_confidence(check)
        if check.passed("feature_spacing", "cutoff", "length_scale"):
            reach = 2.0 * self.cutoff * self.length_scale
            check.require(
                "feature_spacing",
                self.feature_spacing <= reach,
                f"must not exceed 2 * cutoff * length_scale = {reach:g} km: some cells would "
                "touch no feature",
            )
        check.done()


@dataclass(frozen=True)
class GridMapperParams:
    """Options of the log-odds occupancy grid (:class:`adoc_cvx.mapping.GridMapper`).

    Parameters
    ----------
    prior_logit : float
        Log-odds of a prior cell (+ occupied, - free), > 0 and at most ``clamp_logit``.
    prior_confidence : float
        How far the prior map is trusted, in (0, 1]: a prior cell starts at
        +-``prior_confidence * prior_logit``; the planner's weight of obstacles known only
        from the prior (as for :class:`HilbertParams`).
    hit_logit : float
        Log-odds increment of an observation of an occupied cell, > 0.
    miss_logit : float
        Log-odds increment of an observation of a free cell, < 0.
    clamp_logit : float
        The log-odds are clamped to [-clamp_logit, clamp_logit], > 0.

    Raises
    ------
    ParameterError
        Naming each rejected field.
    """

    prior_logit: float = 2.0
    prior_confidence: float = 1.0
    hit_logit: float = 2.5
    miss_logit: float = -2.5
    clamp_logit: float = 5.0

    def __post_init__(self) -> None:
        check = Checks(self)
        positive = ("prior_logit", "hit_logit", "clamp_logit")
        check.number(*positive, rule="must be > 0", test=lambda v: v > 0)
        check.number("miss_logit", rule="must be < 0", test=lambda v: v < 0)
        _check_confidence(check)
        if check.passed("prior_logit", "clamp_logit"):
            check.require(
                "prior_logit",
                self.prior_logit <= self.clamp_logit,
                f"must not exceed clamp_logit ({self.clamp_logit:g})",
            )
        check.done()


#: The parameter dataclass of each mapper kind (the kinds :func:`make_mapper` accepts).
MAPPER_PARAMS: FrozenMapping = FrozenMapping({"hilbert": HilbertParams, "grid": GridMapperParams})

#: Each mapper kind's options and their defaults, generated from :data:`MAPPER_PARAMS`.
MAPPER_OPTIONS: FrozenMapping = FrozenMapping(
    {
        kind: FrozenMapping({f.name: f.default for f in dataclasses.fields(cls)})
        for kind, cls in MAPPER_PARAMS.items()
    }
)
