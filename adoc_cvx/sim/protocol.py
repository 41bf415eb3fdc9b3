"""What the simulator needs of a method: :class:`SwarmMethod`, the :class:`MethodTarget` it
returns each step, and the factory signature.

The simulator owns this interface and the methods (:mod:`adoc_cvx.methods`, one layer up)
implement it, so the loop never imports a method: it is handed a factory."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from adoc_cvx.config import ScenarioConfig
from adoc_cvx.mapping import MapUpdate
from adoc_cvx.ot import GMM
from adoc_cvx.world import OccupancyGrid


@dataclass(frozen=True)
class MethodTarget:
    """What a method asks of the controller this step: a PDF or one point per robot."""

    pdf: GMM | None = None
    points: np.ndarray | None = None
    #: the PDF is the final goal (the plan has reached phi_f): the controller's far-field rule
    #: then counts a component as filled only by the robots inside its 99 % ellipse
    final: bool = False
    #: the map the controller routes the robots on (None: the learned map m_k); the safety
    #: layer always keeps them off the obstacles of m_k
    route_map: OccupancyGrid | None = None
    #: one flag per component of ``pdf``: the scouts' components, which the transport law
    #: serves first, each by its nearest robots (None: no scouts)
    scouts: np.ndarray | None = None


class SwarmMethod(Protocol):
    """The interface every planning method implements."""

    name: str

    def reset(self, positions: np.ndarray, obstacle_map: OccupancyGrid) -> None: ...

    def target(
        self,
        step: int,
        positions: np.ndarray,
        obstacle_map: OccupancyGrid,
        map_update: MapUpdate,
    ) -> MethodTarget: ...

    @property
    def replan_records(self) -> list[Any]: ...


class MethodFactory(Protocol):
    """``factory(config, *, rng) -> SwarmMethod``: how the simulator builds a method (a
    method class is one)."""

    def __call__(self, config: ScenarioConfig, *, rng: np.random.Generator) -> SwarmMethod: ...
