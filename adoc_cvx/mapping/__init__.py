"""Online obstacle maps: the mapper protocol, the log-odds grid and the Hilbert map (eq. 1),
and their parameter dataclasses."""

from .mappers import GridMapper, HilbertMapper, Mapper, MapUpdate, make_mapper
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
