"""Building a mapper by name: :func:`make_mapper`."""

from __future__ import annotations

from adoc_cvx.mapping.base import _BaseMapper
from adoc_cvx.mapping.grid_mapper import GridMapper
from adoc_cvx.mapping.hilbert import HilbertMapper
from adoc_cvx.mapping.params import MAPPER_OPTIONS, MAPPER_PARAMS, GridMapperParams, HilbertParams
from adoc_cvx.world import OccupancyGrid

__all__ = ["make_mapper"]


_MAPPERS: dict[str, type[_BaseMapper]] = {"hilbert": HilbertMapper, "grid": GridMapper}


def make_mapper(
    kind: str,
    *,
    truth: OccupancyGrid,
    prior: OccupancyGrid,
    sensor_radius: float,
    occlusion: bool = False,
    params: HilbertParams | GridMapperParams | None = None,
    **options: object,
) -> HilbertMapper | GridMapper:
    """Build a mapper by name.

    Parameters
    ----------
    kind : {"hilbert", "grid"}
    truth : OccupancyGrid
        The true obstacles (what the sensors measure).
    prior : OccupancyGrid
        The prior map B_0, same geometry as ``truth``.
    sensor_radius : float
        Range r of the sensors (km).
    occlusion : bool
        Line-of-sight sensing (see :func:`adoc_cvx.world.sensed_mask`).
    params : HilbertParams or GridMapperParams, optional
        The kind's options as its parameter dataclass (:data:`MAPPER_PARAMS`), instead of
        ``**options``.
    **options
        The kind's options, listed with defaults in :data:`MAPPER_OPTIONS`.

    Returns
    -------
    HilbertMapper or GridMapper

    Raises
    ------
    ValueError
        Unknown kind (lists the kinds) or option (lists the kind's options).
    TypeError
        ``params`` of another kind's class, or given together with ``**options``.
    """
    mappers = _MAPPERS
    if kind not in mappers:
        raise ValueError(f"unknown mapper kind {kind!r}; expected one of {', '.join(mappers)}")
    allowed = MAPPER_OPTIONS[kind]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValueError(
            f"unknown option(s) {', '.join(map(repr, unknown))} for mapper {kind!r}; "
            f"allowed: {', '.join(allowed)}"
        )
    if params is not None:
        if options or not isinstance(params, MAPPER_PARAMS[kind]):
            raise TypeError(
                f"params must be a {MAPPER_PARAMS[kind].__name__} given without **options, "
                f"got {type(params).__name__}" + (" and options" if options else "")
            )
        options = {name: getattr(params, name) for name in allowed}
    return mappers[kind](truth, prior, sensor_radius, occlusion, **options)  # type: ignore[arg-type]
