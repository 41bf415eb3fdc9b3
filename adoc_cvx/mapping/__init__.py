"""Online obstacle maps: the mapper protocol, the log-odds grid and the Hilbert map (eq. 1)."""

from .mappers import MAPPER_OPTIONS, GridMapper, HilbertMapper, Mapper, MapUpdate, make_mapper

__all__ = [
    "MapUpdate",
    "Mapper",
    "HilbertMapper",
    "GridMapper",
    "MAPPER_OPTIONS",
    "make_mapper",
]
