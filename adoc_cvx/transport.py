"""Deprecated: ``adoc_cvx.transport`` moved to :mod:`adoc_cvx.ot` (its modules
:mod:`~adoc_cvx.ot.solvers`, :mod:`~adoc_cvx.ot.wg_metric` and :mod:`~adoc_cvx.ot.step_lp`);
import from :mod:`adoc_cvx.ot`."""

import warnings

from adoc_cvx.ot import *  # noqa: F403
from adoc_cvx.ot import __all__  # noqa: F401

warnings.warn(
    "adoc_cvx.transport is deprecated; import from adoc_cvx.ot instead",
    DeprecationWarning,
    stacklevel=2,
)
