"""Deprecated: ``adoc_cvx.gmm`` moved to :mod:`adoc_cvx.ot`; import from there."""

import warnings

from adoc_cvx.ot import *  # noqa: F403
from adoc_cvx.ot import __all__  # noqa: F401

warnings.warn(
    "adoc_cvx.gmm is deprecated; import from adoc_cvx.ot instead",
    DeprecationWarning,
    stacklevel=2,
)
