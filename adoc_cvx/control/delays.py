r"""Delay pricing: the transport law's fields measure travel time at the speeds the robots
achieve (``control.delay_levels``; beyond the paper), from the step the swarm queues
(``control.delay_trigger``, :class:`~adoc_cvx.control.transport_law.TrackingParams`).

The transport law routes robots along shortest paths of a coarse grid
(:class:`~adoc_cvx.control.geodesic_fields.GeodesicFields`). Shortest paths from many starts
meet at the corners of obstacles, so with many robots the few cells at a corner fill up, the
safety layer holds the robots there back and a queue forms, while the rest of the passage
stays empty: the fields price length, and a queue costs time. Delay pricing measures each
coarse cell's delay from the steps the safety layer shortened and lets the fields price it,
the cost of a route becoming its travel time at the speeds the robots achieve (a Wardrop
equilibrium's cost; the speed field of continuum crowds, Treuille et al. 2006, measured
instead of modelled).

* **Observation.** For each robot the law sent a step at its last call (of length
  :math:`\ell_i > 0`), the achieved fraction :math:`a_i = |p_i - p_i^{prev}| / \ell_i`, clipped
  to ``[1 / DELAY_CAP, 1]`` (a robot that did not move counts as one at a tenth of the speed).
  A cell's observed delay is the excess of its robots' harmonic-mean slowness,
  :math:`n / \sum_i a_i - 1`: the extra time, in crossing times, a robot needs to cross it.
  A queue's waiting time per cell is the same number: with a share :math:`1 - a` of its
  robots held, a cell's throughput is :math:`a` of the free flow's.
* **Memory.** An exponential average at the rate :math:`\alpha = \min(1, v\Delta t / s)`
  per step (:math:`s` the coarse cell, ``control.path_grid``): one cell crossing time.
  Cells without an observation decay toward 0 at the same rate.
* **Levels.** The delay is priced in whole multiples of ``delay_levels`` crossing times
  (rounded down): a cell's cost is multiplied by ``1 + level``, smaller delays are not
  priced, and the fields are rebuilt only when a cell changes level. Without bodies the
  safety layer holds nobody back and nothing is priced.

Decisions (docs/decisions.md, "control"):

* the transport law's fields price the delays its robots meet (`control.delay_levels`)
"""

from __future__ import annotations

import numpy as np

__all__ = ["DELAY_CAP", "QUEUE_WINDOW", "DelayMap", "QueueWatch", "achieved_fractions"]

#: steps over which the share of robots the safety layer held back is averaged for
#: ``delay_trigger``: about an hour, twenty crossings of a coarse cell, which a crowd passing
#: a gap does not fill and a queue does (docs/decisions.md, "delay pricing starts when the
#: swarm queues")
QUEUE_WINDOW = 100

#: the slowest a robot is counted: a robot that did not move at all counts as one at
#: 1 / DELAY_CAP of the speed (a finite delay, 9 crossing times, for a full stop)
DELAY_CAP = 10.0


def achieved_fractions(
    previous: np.ndarray, sent: np.ndarray, now: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Which robots were sent a step, and the fraction of it each achieved.

    Parameters
    ----------
    previous : ndarray, shape (N, 2)
        The positions the last step started from.
    sent : ndarray, shape (N, 2)
        Where the last step sent the robots.
    now : ndarray, shape (N, 2)
        Where they are (after the safety layer).

    Returns
    -------
    moved : ndarray of bool, shape (N,)
        Robots sent a step of positive length.
    fraction : ndarray, shape (moved.sum(),)
        ``|now - previous| / |sent - previous|`` of those robots, clipped to
        ``[1 / DELAY_CAP, 1]``.
    """
    intended = np.linalg.norm(sent - previous, axis=1)
    moved = intended > 0
    got = np.linalg.norm(now[moved] - previous[moved], axis=1) / intended[moved]
    return moved, np.clip(got, 1.0 / DELAY_CAP, 1.0)


class DelayMap:
    """Each coarse cell's smoothed delay (crossing times per crossing) and its priced level.

    Parameters
    ----------
    levels : float
        Spacing of the priced levels (crossing times), > 0.
    rate : float
        Weight of a new observation in the exponential average, in (0, 1].

    Attributes
    ----------
    delay : ndarray, shape (cells,)
        The smoothed delays (empty before the first observation).
    """

    def __init__(self, levels: float, rate: float) -> None:
        if not levels > 0:
            raise ValueError(f"levels must be > 0, got {levels!r}")
        if not 0 < rate <= 1:
            raise ValueError(f"rate must be in (0, 1], got {rate!r}")
        self.levels = float(levels)
        self.rate = float(rate)
        self.delay = np.zeros(0)

    def observe(self, cells: np.ndarray, fraction: np.ndarray, n_cells: int) -> np.ndarray:
        """Fold one step's observations into the average; return the priced levels.

        Parameters
        ----------
        cells : ndarray of int, shape (M,)
            The coarse cell of each robot that was sent a step.
        fraction : ndarray, shape (M,)
            The fraction of its step each achieved (:func:`achieved_fractions`).
        n_cells : int
            Cells of the coarse grid (the average restarts when it changes).

        Returns
        -------
        ndarray, shape (n_cells,)
            ``floor(delay / levels) * levels``: the delay each cell's cost is priced at.
        """
        if self.delay.size != n_cells:
            self.delay = np.zeros(n_cells)
        count = np.bincount(cells, minlength=n_cells)
        total = np.bincount(cells, fraction, minlength=n_cells)
        seen = count > 0
        observed = np.zeros(n_cells)
        observed[seen] = count[seen] / total[seen] - 1.0
        # cells without an observation decay toward 0 at the same rate
        self.delay = np.where(
            seen, self.delay + self.rate * (observed - self.delay), self.delay * (1.0 - self.rate)
        )
        return np.floor(self.delay / self.levels) * self.levels


class QueueWatch:
    """The share of robots the safety layer held back, averaged over the last
    :data:`QUEUE_WINDOW` steps: the step it first reaches ``trigger`` (delay pricing starts
    there and stays on) and its largest value over the run.

    Parameters
    ----------
    trigger : float or None
        The ``delay_trigger``; 0 starts at the first step, None never (pricing off). The
        averages are kept either way, for :attr:`peak`.

    Attributes
    ----------
    started : int or None
        The step (0-based, counting :meth:`record` calls) at which the average first
        reached ``trigger``; None while it has not.
    peak : float or None
        The largest average over a full window so far; None before :data:`QUEUE_WINDOW`
        steps.
    """

    def __init__(self, trigger: float | None) -> None:
        self.trigger = trigger
        self.started: int | None = 0 if trigger == 0 else None
        self.peak: float | None = None
        self._shares = np.zeros(QUEUE_WINDOW)  # the last steps' shares, a ring
        self._steps = 0

    def record(self, held: np.ndarray) -> None:
        """One step's robots held back (bool, shape (N,))."""
        self._shares[self._steps % QUEUE_WINDOW] = held.mean() if held.size else 0.0
        if self._steps + 1 >= QUEUE_WINDOW:
            mean = float(self._shares.mean())
            self.peak = mean if self.peak is None else max(self.peak, mean)
            if self.started is None and self.trigger is not None and mean >= self.trigger:
                self.started = self._steps
        self._steps += 1
