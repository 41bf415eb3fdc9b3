"""Online obstacle maps: the mapper protocol, the log-odds grid and the Hilbert map (eq. 1).

Modules: :mod:`~adoc_cvx.mapping.base` (:class:`MapUpdate`, the :class:`Mapper` protocol, the
shared sensing bookkeeping), :mod:`~adoc_cvx.mapping.params` (each kind's options as a
parameter dataclass, :data:`MAPPER_OPTIONS`), :mod:`~adoc_cvx.mapping.grid_mapper`
(:class:`GridMapper`), :mod:`~adoc_cvx.mapping.hilbert` (:class:`HilbertMapper`) and
:mod:`~adoc_cvx.mapping.factory` (:func:`make_mapper`).
"""

from .base import Mapper, MapUpdate
from .factory import make_mapper
from .grid_mapper import GridMapper
from .hilbert import HilbertMapper
from .params import MAPPER_OPTIONS, MAPPER_PARAMS, GridMapperParams, HilbertParams

__all__ = [
    "MapUpdate",
    "Mapper",
    "HilbertMapper",
    "GridMapper",
    "HilbertParams",
    "GridMapperParams",
    "MAPPER_PARAMS",
    "MAPPER_OPTIONS",
    "make_mapper",
]
