"""The cells of a sweep: the product of its axes, each a validated scenario configuration.

:func:`expand_cells` loads (or generates) every scenario and builds every cell's
configuration with :func:`~adoc_cvx.sweep.apply_overrides` before anything runs, so a bad
override, an unknown scenario or family parameter, or two cells with the same configuration
fail up front. A cell is identified by a hash of its configuration (every key but
``output.dir``): the same hash means the same run, wherever and whenever it runs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from adoc_cvx.config import ScenarioConfig, config_to_dict, load_config
from adoc_cvx.exceptions import ConfigError

from .overrides import apply_overrides
from .spec import FamilyScenarios, SweepSpec

__all__ = ["Cell", "expand_cells", "config_hash", "KEY_COLUMNS"]

#: The columns that identify a cell in the results table (then one per ``set`` key).
KEY_COLUMNS: tuple[str, ...] = (
    "cell_id",
    "config_hash",
    "scenario",
    "family",
    "scenario_seed",
    "method",
    "solver",
    "seed",
    "robots",
)
#: Problems listed in full before the rest are counted.
_MAX_LISTED = 12


@dataclass(frozen=True)
class Cell:
    """One run of a sweep.

    Attributes
    ----------
    scenario : str
        The scenario's name (``config.name``).
    family : str
        The family of a generated scenario, else the scenario's name.
    scenario_seed : int or None
        The generator's seed of a family scenario.
    method, solver : str
    seed, robots : int
        The run seed and the number of robots.
    settings : tuple of (str, object)
        The values of the ``set`` axis in this cell.
    config : ScenarioConfig
        The validated configuration the cell runs.
    config_hash : str
        :func:`config_hash` of ``config``.
    """

    scenario: str
    family: str
    scenario_seed: int | None
    method: str
    solver: str
    seed: int
    robots: int
    settings: tuple[tuple[str, Any], ...]
    config: ScenarioConfig
    config_hash: str

    @property
    def cell_id(self) -> str:
        """A readable unique name, also the cell's run directory: ``small-adoc-s0-<hash>``."""
        slug = re.sub(r"[^A-Za-z0-9._-]+", "_", self.scenario).strip("._") or "scenario"
        return f"{slug}-{self.method}-s{self.seed}-{self.config_hash[:12]}"

    def keys(self) -> dict[str, Any]:
        """The cell's key columns of the results table (:data:`KEY_COLUMNS`, then the
        ``set`` keys)."""
        values = (
            self.cell_id,
            self.config_hash,
            self.scenario,
            self.family,
            self.scenario_seed,
            self.method,
            self.solver,
            self.seed,
            self.robots,
        )
        return dict(zip(KEY_COLUMNS, values, strict=True)) | dict(self.settings)


def config_hash(config: ScenarioConfig) -> str:
    """SHA-256 (hex) of the configuration's YAML form without ``output.dir`` (where results
    go does not change them)."""
    data = config_to_dict(config)
    data["output"].pop("dir", None)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _family_generator():
    try:
        from adoc_cvx.scenarios import generate
    except ImportError:
        raise ConfigError(
            "scenario families need adoc_cvx.scenarios.generate, which this installation "
            "does not provide"
        ) from None
    return generate


def _scenario_source(name: str, base_dir: str | None) -> str | Path:
    if base_dir is not None and not Path(name).is_absolute():
        candidate = Path(base_dir) / name
        if candidate.is_file():
            return candidate
    return name


def _scenarios(
    spec: SweepSpec, problems: list[str]
) -> Iterator[tuple[str, int | None, ScenarioConfig]]:
    """(family label, generator seed, config) of every scenario of the sweep."""
    for i, entry in enumerate(spec.scenarios):
        if isinstance(entry, str):
            try:
                config = load_config(_scenario_source(entry, spec.base_dir))
            except ConfigError as exc:
                problems.append(f"scenarios[{i}] ({entry}): {exc}")
                continue
            yield config.name, None, config
            continue
        yield from _family_scenarios(i, entry, problems)


def _family_scenarios(
    i: int, entry: FamilyScenarios, problems: list[str]
) -> Iterator[tuple[str, int | None, ScenarioConfig]]:
    try:
        generate = _family_generator()
    except ConfigError as exc:
        problems.append(f"scenarios[{i}] (family {entry.family}): {exc}")
        return
    for seed in entry.seeds:  # a few generated scenarios
        where = f"scenarios[{i}] (family {entry.family}, seed {seed})"
        try:
            config = generate(entry.family, seed, **dict(entry.params))
        except (ValueError, TypeError) as exc:  # ConfigError is a ValueError
            problems.append(f"{where}: {exc}")
            continue
        if not isinstance(config, ScenarioConfig):
            problems.append(f"{where}: the generator returned {type(config).__name__}")
            continue
        yield entry.family, seed, config


def _raise(problems: list[str], what: str) -> None:
    if not problems:
        return
    listed = problems[:_MAX_LISTED]
    more = len(problems) - len(listed)
    tail = [f"  ... and {more} more"] if more else []
    lines = [f"  - {p}".replace("\n", "\n    ") for p in listed]
    raise ConfigError("\n".join([f"{what} ({len(problems)} problem(s)):", *lines, *tail]))


def _axis_overrides(spec: SweepSpec) -> list[tuple[dict[str, Any], tuple[tuple[str, Any], ...]]]:
    """Every combination of the axes other than the scenario: (overrides, settings)."""
    solvers = spec.solvers if spec.solvers is not None else (None,)
    robots = spec.robots if spec.robots is not None else (None,)
    keys = [key for key, _ in spec.settings]
    combos = list(itertools.product(*(values for _, values in spec.settings)))
    out = []
    for method, solver, count, combo, seed in itertools.product(
        spec.methods, solvers, robots, combos, spec.seeds
    ):
        overrides: dict[str, Any] = {"planner.method": method, "seed": seed}
        if solver is not None:
            overrides["planner.solver"] = solver
        if count is not None:
            overrides["robots.count"] = count
        settings = tuple(zip(keys, combo, strict=True))
        out.append((overrides | dict(settings), settings))
    return out


def expand_cells(spec: SweepSpec) -> tuple[Cell, ...]:
    """Every cell of a sweep, each with its validated configuration, in product order
    (scenario, method, solver, robots, ``set`` values, seed).

    Raises
    ------
    ConfigError
        Before any run: for a scenario that does not load (unknown name, bad file), a family
        when ``adoc_cvx.scenarios.generate`` is missing or rejects its parameters, a cell
        whose overrides the schema rejects (the message names the cell and the key), or two
        cells with the same configuration.
    """
    problems: list[str] = []
    scenarios = list(_scenarios(spec, problems))
    _raise(problems, "the sweep's scenarios do not load")
    axes = _axis_overrides(spec)
    cells: list[Cell] = []
    for family, scenario_seed, base in scenarios:
        for overrides, settings in axes:  # cells: each one configuration, built once
            try:
                config = apply_overrides(base, overrides)
            except ConfigError as exc:
                where = f"{base.name} / {overrides['planner.method']} / seed {overrides['seed']}"
                problems.append(f"cell {where}: {exc}")
                continue
            cells.append(
                Cell(
                    scenario=config.name,
                    family=family,
                    scenario_seed=scenario_seed,
                    method=config.planner.method,
                    solver=config.planner.solver,
                    seed=int(overrides["seed"]),
                    robots=int(config.robots.count),
                    settings=settings,
                    config=config,
                    config_hash=config_hash(config),
                )
            )
    _raise(problems, "the sweep's cells are invalid")
    _check_unique(cells)
    return tuple(cells)


def _check_unique(cells: list[Cell]) -> None:
    first: dict[str, Cell] = {}
    problems = []
    for cell in cells:
        other = first.setdefault(cell.config_hash, cell)
        if other is not cell:
            problems.append(
                f"{cell.scenario} / {cell.method} / seed {cell.seed} {dict(cell.settings)} has "
                f"the same configuration as {other.scenario} / {other.method} / seed "
                f"{other.seed} {dict(other.settings)}"
            )
    _raise(problems, "the sweep repeats cells")
