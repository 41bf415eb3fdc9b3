r"""Pieces shared by the scenario families: the settings every family takes, the YAML-form
document they all start from, and random mixtures and obstacles that stay valid by
construction.

Layout rules (all families)
---------------------------
* The collocation grid (62) has 1 km spacing, so its means sit at half-integer coordinates.
  Walls are centred on *integer* x (between two columns of collocation means, like the
  built-in ``small`` scenario) and gaps are centred on half-integer y (on a row of
  collocation means), so that a component can pass through the middle of a gap.
* The collocation covariance is :math:`\sigma^2 I` with
  :math:`\sigma^2 = \min(0.3, (p / 4)^2)` for the narrowest passage :math:`p` (km) the family
  builds (:func:`collocation_variance`): 0.3 for 2.2 km and wider (the ``small`` scenario's
  value), 0.09 for a 1.2 km gap. A component centred in a gap then has at most about 0.05 of
  its mass beyond the gap's edges, so the plan's obstacle mass stays below the planner's
  bound of 0.05 (a wider covariance makes the planner warn about obstacle mass).
* Start components sit in the strip :math:`x \in [1.5, 2.5]` km, goal components in
  :math:`x \in [W - 2.5, W - 1.5]` km (unless the family says otherwise); obstacles keep
  clear of both strips.
* Numbers are rounded (means and obstacle coordinates to 0.01 km, covariances to
  0.001 km², weights to multiples of 0.001 that sum to 1 exactly) so that a scenario written
  as YAML reads well and loads back equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from adoc_cvx.exceptions import ConfigError

__all__ = [
    "CommonParams",
    "param",
    "collocation_variance",
    "sized_max_steps",
    "base_document",
    "gmm_section",
    "rounded_weights",
    "random_covariances",
    "strip_means",
    "strip_mixtures",
    "lattice_cells",
    "jittered_lattice",
    "random_shapes",
    "require",
]

#: x-range (km) of the start strip; the goal strip is its mirror image at the right side.
START_STRIP = (1.5, 2.5)
#: Robot speed (km/h), time step (h) and sensor radius (km) of the paper (Section VIII).
SPEED, DT, SENSOR_RADIUS = 5.0, 0.01, 1.0
#: Start and goal covariances: variance ranges (km²).
START_VARIANCE = (0.15, 0.4)
GOAL_VARIANCE = (0.15, 0.35)
#: The paper's robot-robot influence radius phi (km), set for N = 500 robots.
PAPER_RHO_ROBOT = 0.1
#: The paper scenario's robot body radius (km), ``robots.radius``.
PAPER_BODY_RADIUS = 0.01


def param(default: Any, doc: str) -> Any:
    """A dataclass field with a default and a one-line description (shown by
    ``adoc-cvx scenarios``)."""
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class CommonParams:
    """Settings every family takes (each family's dataclass repeats them with its own
    defaults)."""

    #: The family's name (used in error messages).
    family: ClassVar[str] = "common"

    width: float = param(20.0, "region width W (km), a whole number")
    height: float = param(16.0, "region height H (km), a whole number")
    robots: int = param(500, "number of robots N")
    resolution: float = param(0.1, "mapping resolution (km): 0.05 or 0.1")
    max_steps: int | None = param(None, "step budget T_f (null: sized to the region)")

    def __post_init__(self) -> None:
        family = self.family
        for name, value in self.items():
            kind = _field_type(type(self), name)
            _check_type(family, name, value, kind)
        for name in ("width", "height"):
            size = getattr(self, name)
            require(
                size >= 6 and float(size).is_integer(),
                family,
                name,
                f"must be a whole number of km, at least 6 (got {size!r})",
            )
        require(self.robots >= 1, family, "robots", f"must be >= 1 (got {self.robots!r})")
        require(
            self.resolution in (0.05, 0.1),
            family,
            "resolution",
            f"must be 0.05 or 0.1 (got {self.resolution!r})",
        )
        require(
            self.max_steps is None or self.max_steps >= 1,
            family,
            "max_steps",
            f"must be >= 1 or null (got {self.max_steps!r})",
        )

    def items(self) -> list[tuple[str, Any]]:
        """``(name, value)`` of every parameter, in declaration order."""
        return [(f.name, getattr(self, f.name)) for f in fields(self)]


def _field_type(cls: type, name: str) -> str:
    annotation = {f.name: f.type for f in fields(cls)}[name]
    return str(annotation)


def _check_type(family: str, name: str, value: Any, kind: str) -> None:
    """Check ``value`` against the annotation string ``kind`` (``float``, ``int``, ``bool``,
    ``int | None``)."""
    if value is None:
        require("None" in kind, family, name, "must not be null")
        return
    if kind.startswith("bool"):
        ok = isinstance(value, bool)
    elif kind.startswith("int"):
        ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
    else:
        ok = isinstance(value, int | float | np.number) and not isinstance(value, bool)
        ok = ok and math.isfinite(value)
    require(ok, family, name, f"expected {kind.split(' ')[0]}, got {value!r}")


def require(condition: bool, family: str, name: str, message: str) -> None:
    """Raise :class:`~adoc_cvx.exceptions.ConfigError` naming the family's parameter unless
    ``condition`` holds."""
    if not condition:
        raise ConfigError(f"scenario family {family!r}: parameter {name}: {message}")


def collocation_variance(passage: float) -> float:
    r""":math:`\sigma^2` (km²) of the collocation covariance for a narrowest passage of
    ``passage`` km: :math:`\min(0.3, (p/4)^2)`, rounded to 0.001."""
    return round(min(0.3, (passage / 4.0) ** 2), 3)


def sized_max_steps(path_length: float) -> int:
    """A step budget for a route of ``path_length`` km: 2.5 times the steps the robots need
    at full speed, rounded up to a hundred (the paper's 20 x 16 km scenario: 2000)."""
    steps = 2.5 * path_length / (SPEED * DT)
    return int(100 * math.ceil(steps / 100))


def base_document(
    params: CommonParams, name: str, seed: int, passage: float, path_length: float
) -> dict[str, Any]:
    """The YAML-form scenario every family fills in: the paper's speed, time step and sensor,
    mapping at ``params.resolution``, collocation covariance for ``passage`` and a step
    budget for ``path_length`` (km); ``initial``, ``goal`` and ``obstacles`` are left to the
    family."""
    var = collocation_variance(passage)
    steps = params.max_steps if params.max_steps is not None else sized_max_steps(path_length)
    return {
        "name": name,
        "seed": int(seed),
        "region": {"width": float(params.width), "height": float(params.height)},
        "robots": {"count": int(params.robots), "speed": SPEED},
        "time": {"dt": DT, "max_steps": int(steps)},
        "obstacles": {"truth": [], "prior": []},
        "sensor": {"radius": SENSOR_RADIUS, "occlusion": False},
        "mapping": {"kind": "hilbert", "resolution": float(params.resolution), "options": {}},
        "planner": {
            "method": "adoc",
            "collocation": {"spacing": 1.0, "covariance": [[var, 0.0], [0.0, var]]},
            "d_th": 2.5,
        },
        "output": {"dir": f"runs/{name}", "figures": True, "animation": False},
    }


def gmm_section(weights: np.ndarray, means: np.ndarray, covariances: np.ndarray) -> dict:
    """The ``initial``/``goal`` YAML section of a mixture, shapes (n,), (n, 2), (n, 2, 2)."""
    return {
        "weights": [float(w) for w in weights],
        "means": np.round(means, 2).tolist(),
        "covariances": np.round(covariances, 3).tolist(),
    }


def rounded_weights(raw: np.ndarray) -> np.ndarray:
    """``raw`` (positive, shape (n,)) normalised to multiples of 0.001 summing to exactly 1
    in thousandths (largest remainders), each at least 0.001."""
    raw = np.asarray(raw, dtype=float)
    n = raw.size
    share = 1000 * raw / raw.sum()
    units = np.maximum(np.floor(share).astype(int), 1)
    short = 1000 - int(units.sum())
    order = np.argsort(-(share - np.floor(share)), kind="stable")
    if short > 0:
        units[order[:short]] += 1
    elif short < 0:  # only when the minimum of 1 pushed some up
        big = np.argsort(-units, kind="stable")
        units[big[:-short]] -= 1
    if n and units.min() < 1:  # pragma: no cover - n <= 1000 keeps every unit >= 1
        raise ConfigError("too many mixture components for 0.001 weights")
    return units / 1000.0


def random_covariances(
    rng: np.random.Generator, n: int, variance: tuple[float, float], max_correlation: float = 0.3
) -> np.ndarray:
    """``n`` random SPD covariances, shape (n, 2, 2): variances uniform in ``variance``
    (km²), correlation uniform in ``[-max_correlation, max_correlation]`` (< 1, so SPD),
    rounded to 0.001 km²."""
    lo, hi = variance
    var = rng.uniform(lo, hi, size=(n, 2))
    corr = rng.uniform(-max_correlation, max_correlation, size=n)
    cov = np.zeros((n, 2, 2))
    cov[:, 0, 0], cov[:, 1, 1] = var[:, 0], var[:, 1]
    cov[:, 0, 1] = cov[:, 1, 0] = corr * np.sqrt(var[:, 0] * var[:, 1])
    return np.round(cov, 3)


def strip_means(
    rng: np.random.Generator, n: int, x_range: tuple[float, float], height: float
) -> np.ndarray:
    """``n`` means, shape (n, 2), one per horizontal band of height ``height / n``: x uniform
    in ``x_range``, y the band's centre moved by at most a quarter band (and 0.5 km)."""
    band = height / n
    centres = band * (np.arange(n) + 0.5)
    jitter = min(0.25 * band, 0.5)
    y = centres + rng.uniform(-jitter, jitter, size=n)
    x = rng.uniform(*x_range, size=n)
    return np.round(np.column_stack([x, y]), 2)


def strip_mixtures(rng: np.random.Generator, p: Any) -> tuple[dict, dict, np.ndarray]:
    """Start mixture in the left strip, goal mixture in the right strip (YAML sections) and
    the goal means, shape (n_goal, 2)."""
    w = p.width
    starts = strip_means(rng, p.n_start, START_STRIP, p.height)
    goals = strip_means(rng, p.n_goal, (w - START_STRIP[1], w - START_STRIP[0]), p.height)
    initial = gmm_section(
        rounded_weights(rng.uniform(0.5, 1.0, p.n_start)),
        starts,
        random_covariances(rng, p.n_start, START_VARIANCE),
    )
    goal = gmm_section(
        rounded_weights(rng.uniform(0.5, 1.0, p.n_goal)),
        goals,
        random_covariances(rng, p.n_goal, GOAL_VARIANCE),
    )
    return initial, goal, goals


def lattice_cells(box: tuple[float, float, float, float], cell: float) -> tuple[int, int]:
    """(nx, ny): how many whole ``cell``-km cells fit across and up ``box`` = (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = box
    nx = max(int(math.floor((x1 - x0) / cell + 1e-9)), 0)
    ny = max(int(math.floor((y1 - y0) / cell + 1e-9)), 0)
    return nx, ny


def jittered_lattice(
    rng: np.random.Generator,
    n: int,
    box: tuple[float, float, float, float],
    cell: float,
    margin: float | np.ndarray,
) -> np.ndarray:
    """``n`` points in distinct random cells of a ``cell``-km lattice centred in ``box``, each
    moved at random but kept ``margin`` (km; a scalar or one per point, shape (n,)) from its
    cell's edges. Returns shape (n, 2); ``n`` must not exceed the cells (the caller checks
    with :func:`lattice_cells`)."""
    nx, ny = lattice_cells(box, cell)
    if n > nx * ny:
        raise ConfigError(f"{n} points do not fit in {nx * ny} lattice cells")
    x0, y0, x1, y1 = box
    ox = x0 + 0.5 * ((x1 - x0) - nx * cell)
    oy = y0 + 0.5 * ((y1 - y0) - ny * cell)
    chosen = rng.choice(nx * ny, size=n, replace=False)
    col, row = chosen % nx, chosen // nx
    free = np.maximum(0.5 * cell - np.broadcast_to(margin, (n,)), 0.0)[:, None]
    offsets = free * rng.uniform(-1.0, 1.0, size=(n, 2))
    centres = np.column_stack([ox + (col + 0.5) * cell, oy + (row + 0.5) * cell])
    return centres + offsets


def random_shapes(
    rng: np.random.Generator, centres: np.ndarray, radii: np.ndarray, n_discs: int
) -> list[dict[str, Any]]:
    """Obstacle items at ``centres`` (shape (n, 2)) with ``radii`` (shape (n,), km): the first
    ``n_discs`` circles, the rest star-shaped polygons of 3-7 vertices inside the disc of
    their radius (a loop over the obstacles: this runs once per generated scenario)."""
    items: list[dict[str, Any]] = []
    for i in range(centres.shape[0]):
        cx, cy = (round(float(v), 2) for v in centres[i])
        r = round(float(radii[i]), 2)
        if i < n_discs:
            items.append({"circle": [cx, cy, r]})
            continue
        k = int(rng.integers(3, 8))
        step = 2 * math.pi / k
        angles = step * np.arange(k) + rng.uniform(-0.3 * step, 0.3 * step, size=k)
        angles += rng.uniform(0, 2 * math.pi)
        reach = r * rng.uniform(0.6, 1.0, size=k)
        # rounding moves a vertex by < 0.01 km; shrink so the polygon stays in its disc
        reach = np.maximum(reach - 0.01, 0.5 * r)
        xy = np.column_stack([cx + reach * np.cos(angles), cy + reach * np.sin(angles)])
        items.append({"polygon": np.round(xy, 2).tolist()})
    return items
