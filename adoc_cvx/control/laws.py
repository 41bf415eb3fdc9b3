"""The tracking laws by name (``control.law``): :func:`make_controller`.

``transport`` is :class:`~adoc_cvx.control.TransportController`; ``apf`` is the paper's APF
(53)–(57), :class:`~adoc_cvx.control.APFController` with the rules beyond the paper off
(``far_field_fraction = 0``, ``surplus_tolerance = 1``); ``apf-assisted`` is the APF with
those rules as configured. The choice and its measurements:

Decisions (docs/decisions.md, "control"):

* the transport tracking law (`control.law: transport`, ADOC's default)
* `control.law: apf` is the paper's APF; the rules stay only as `apf-assisted`
"""

from __future__ import annotations

import dataclasses
from typing import Any

from adoc_cvx.control.controller import APFController
from adoc_cvx.control.params import APFParams
from adoc_cvx.control.transport_law import CONTROL_LAWS, TrackingParams, TransportController
from adoc_cvx.exceptions import ConfigError

__all__ = ["make_controller", "literal_apf_params", "law_diagnostics"]


def literal_apf_params(params: APFParams) -> APFParams:
    """``params`` with the rules beyond the paper off (far field, surplus, final target)."""
    return dataclasses.replace(params, far_field_fraction=0.0, surplus_tolerance=1.0)


def make_controller(
    params: APFParams, tracking: TrackingParams | None = None, *, law: str | None = None
) -> APFController | TransportController:
    """The controller of ``law`` (default ``tracking.law``).

    Raises
    ------
    ConfigError
        If ``law`` is not one of :data:`~adoc_cvx.control.CONTROL_LAWS`.
    """
    tracking = TrackingParams() if tracking is None else tracking
    law = tracking.law if law is None else law
    if law == "transport":
        return TransportController(params, tracking)
    if law == "apf":
        return APFController(literal_apf_params(params))
    if law == "apf-assisted":
        return APFController(params)
    raise ConfigError(f"control.law: unknown law {law!r}; allowed: {list(CONTROL_LAWS)}")


def law_diagnostics(controller: APFController | TransportController) -> dict[str, Any]:
    """What a run's ``metrics.json`` reports of its law: ``delay_pricing_from_step`` (the
    step delay pricing started at; None if it did not) and ``held_back_peak_share`` (the
    largest mean, over :data:`~adoc_cvx.control.delays.QUEUE_WINDOW` consecutive steps, of
    the share of robots the safety layer held back: what ``control.delay_trigger`` is
    compared with, measured with pricing off too; None for a shorter run). Both are None
    for the APF laws, which have neither."""
    if isinstance(controller, TransportController):
        return {
            "delay_pricing_from_step": controller.queue.started,
            "held_back_peak_share": controller.queue.peak,
        }
    return {"delay_pricing_from_step": None, "held_back_peak_share": None}
