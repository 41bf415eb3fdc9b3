r"""The region, its obstacles and occupancy grids.

Conventions
-----------
The region is W = [0, width] x [0, height] in km. An :class:`OccupancyGrid` stores a boolean
array ``occupied`` of shape (ny, nx); cell (r, c) covers
x in [x0 + c*res, x0 + (c+1)*res) and y in [y0 + r*res, y0 + (r+1)*res): rows are y.

Distances (for the APF obstacle repulsion rho_i) are measured to the nearest occupied cell
*or the region boundary*: the grid is padded with one ring of occupied cells before the
Euclidean distance transform. The field is the distance from a cell centre to the nearest
occupied cell centre minus half a cell (so it approximates the distance to the occupied
cell's edge, and is 0 inside obstacles); between centres it is interpolated bilinearly.

Obstacles and rasterization
---------------------------
Obstacles are closed sets given by frozen shapes :class:`Rect`, :class:`Circle` and
:class:`Polygon` (each with ``.contains(points)``, ``.kind``, ``.bounds``, ``.area``), parsed
from configuration items by :func:`parse_obstacles`. :func:`rasterize` marks a cell occupied
when its *centre* lies in a shape (closed: boundary included). The rasterized area therefore
differs from the true area by at most the cells the shape's boundary passes through (about
perimeter x resolution), and an obstacle thinner than one cell may vanish.

Range sensing (paper Section II)
--------------------------------
The field of view of robot i is the closed disk of radius r around x_i; the sensed set S(t)
is their union. On the grid, :func:`sensed_mask` marks cell (r, c) sensed exactly when
``(xc - x_i)**2 + (yc - y_i)**2 <= r**2`` for some robot, with (xc, yc) the cell centre. It
is computed exactly, with no robots x cells work: for each robot and each grid row its disk
crosses, the sensed columns form one interval (end points fixed up against the rule above);
the intervals go into a per-row difference array (``numpy.bincount``) whose running sum is
the union. Cost: n_robots x (2 r / resolution) intervals plus one pass over the grid.

With ``occlusion=True`` a cell is sensed only if it is also in line of sight: the segment
from the robot to the cell centre, sampled every resolution / 3 at most, meets no occupied
cell of ``truth`` other than the target cell itself and the robot's own cell (the first wall
cell along a ray is seen, what lies behind it is not). Robots farther than
r + sqrt(2) resolution from every occupied cell cannot be occluded and take the exact disk
path; the others are processed in vectorised batches (a summed-area table of the
occluders skips every segment whose bounding box holds none).

Decisions (docs/decisions.md, "world"):

* closed sensing disk, optional occlusion
* obstacle mass outside W is free
* rasterize by cell centre, shapes inside W
"""

from .events import ChangingWorld, ObstacleEvent, event_problems
from .gaussian_mass import (
    ObstacleField,
    obstacle_mass,
    obstacle_mass_change,
    smoothed_obstacle_field,
    validate_means,
)
from .grid import OccupancyGrid
from .sensing import SensorParams, sensed_mask
from .shapes import SHAPE_KINDS, Circle, Polygon, Rect, Region, Shape, parse_obstacles, rasterize

__all__ = [
    "ObstacleEvent",
    "ChangingWorld",
    "event_problems",
    "obstacle_mass",
    "obstacle_mass_change",
    "ObstacleField",
    "smoothed_obstacle_field",
    "validate_means",
    "OccupancyGrid",
    "sensed_mask",
    "SensorParams",
    "Region",
    "Rect",
    "Circle",
    "Polygon",
    "Shape",
    "SHAPE_KINDS",
    "parse_obstacles",
    "rasterize",
]
