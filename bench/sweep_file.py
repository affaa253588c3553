"""Sweep files: a base scenario and a grid of overrides, every point validated as a scenario.

A sweep file names a ``base`` scenario (relative to the sweep file), a ``[grid]`` of quoted
dotted keys to lists of values, and optionally ``seeds = N``: every grid point is run with N
seeds (its own seed and the N - 1 after it). Each point is the base file with the point's
values applied as ``--set`` overrides are (``bench.scenario.apply_overrides``) and validated by
``bench.scenario.scenario_from_dict``; running them is ``bench.sweep``.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from bench.scenario import Scenario, scenario_from_dict
from bench.toml_schema import ScenarioError, apply_overrides, describe, read_toml

__all__ = ["Sweep", "load_sweep", "MAX_SEEDS"]

#: most seeds a sweep may repeat each grid point with
MAX_SEEDS = 1000


@dataclass(frozen=True)
class Sweep:
    """A sweep: the base scenario file, the grid of dotted keys to value lists, and how many
    seeds each grid point is run with (the base scenario's seed, seed + 1, ...)."""

    name: str
    base: Path
    grid: dict[str, tuple]
    source: Path
    seeds: int = 1

    def points(self) -> list[dict[str, Any]]:
        """Returns the cartesian product of the grid as a list of {dotted key: value}."""
        keys = list(self.grid)
        return [dict(zip(keys, combo)) for combo in itertools.product(*(self.grid[k] for k in keys))]

    def scenarios(self) -> list[tuple[dict[str, Any], Scenario]]:
        """Returns (grid values, validated scenario) for every point of the grid."""
        d = read_toml(self.base)
        out = []
        for pt in self.points():
            where = f"{self.source} grid {pt}"
            # source: the base file, so paths in it (a BVH clip) resolve as when it is run alone
            s = scenario_from_dict(apply_overrides(d, pt, where), where, self.base.parent)
            out.append((pt, dataclasses.replace(s, source=str(self.base))))
        return out

    def runs(self) -> list[tuple[dict[str, Any], int, Scenario]]:
        """Returns (grid values, seed, scenario) for every run: each grid point with each of
        the ``seeds`` seeds from the point's own seed on."""
        return [(pt, s.seed + i, dataclasses.replace(s, seed=s.seed + i))
                for pt, s in self.scenarios() for i in range(self.seeds)]


def load_sweep(path) -> Sweep:
    """Returns the validated sweep of a TOML file (every grid point is validated too)."""
    path = Path(path)
    d = read_toml(path)
    unknown = set(d) - {"name", "description", "base", "grid", "seeds"}
    if unknown:
        raise ScenarioError(f"unknown key {sorted(unknown)[0]!r} in sweep; expected name, description, base, grid, "
                            f"seeds ({path})")
    seeds = d.get("seeds", 1)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= MAX_SEEDS:
        raise ScenarioError(f"seeds must be an integer in [1, {MAX_SEEDS}], got {describe(seeds)} ({path})")
    if not isinstance(d.get("base"), str):
        raise ScenarioError(f"base must be the path of a scenario file, got {describe(d.get('base'))} ({path})")
    grid = d.get("grid", {})
    if not isinstance(grid, Mapping) or not grid:
        raise ScenarioError(f"grid must be a table of dotted keys to lists of values, got {describe(grid)} ({path})")
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ScenarioError(f"grid.{k!r} must be a non-empty list, got {describe(v)} ({path})")
    if seeds > 1 and "seed" in grid:
        raise ScenarioError(f"a sweep with seeds = {seeds} must not also have 'seed' in its grid ({path})")
    sw = Sweep(name=str(d.get("name", path.stem)), base=(path.parent / d["base"]).resolve(),
               grid={k: tuple(v) for k, v in grid.items()}, source=path, seeds=seeds)
    sw.scenarios()   # validate every point now, before anything runs
    return sw
