"""Planning a sweep: every (grid point x seed) as a validated config with a stable run name,
and the sweep directory's spec.

Per-run seeds come from ``numpy.random.SeedSequence(base_seed).spawn(n_seeds)``; seed index ``i``
gets the same seed at every grid point, so grid points are paired by seed. Each run's directory
holds its resolved ``config.toml``, so ``mjgoals run --config DIR/runs/<name>/config.toml``
(or the ``command`` recorded in the spec) reproduces it alone.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import re
import shlex
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjgoals.config import Config, ConfigError, load_config, to_dict
from mjgoals.errors import UserError
from mjgoals.run.rundir import (
    child_dir,
    is_empty_dir,
    marker_kind,
    read_json,
    write_json,
    write_marker,
)

SPEC = "sweep_spec.json"
SWEEP_JSON = "sweep.json"
RUNS = "runs"
SPEC_FORMAT = "mjgoals-sweep/1"
#: spec entries that identify a sweep; a re-run whose entries differ is refused
SPEC_IDENTITY = ("format", "grid", "base_seed", "n_seeds", "seeds", "base_config")


def derive_seeds(base_seed: int, n: int) -> list[int]:
    """``n`` run seeds in [0, 2**32) from ``SeedSequence(base_seed).spawn(n)``.

    32-bit so that every consumer accepts them (the body task's ``RandomState`` refuses seeds
    >= 2**32); children of one SeedSequence are independent streams, and a (vanishingly
    unlikely, ~n**2 / 2**33) repeat is refused rather than silently run twice.
    """
    if n < 1:
        raise UserError(f"--seeds must be >= 1, got {n}")
    if base_seed < 0:
        raise UserError(f"--base-seed must be >= 0, got {base_seed}")
    children = np.random.SeedSequence(base_seed).spawn(n)
    seeds = [int(c.generate_state(1, np.uint32)[0]) for c in children]
    if len(set(seeds)) != n:
        raise UserError(f"--base-seed {base_seed}: two derived seeds coincide; pick another")
    return seeds


def parse_grid(items: list[str] | None) -> list[tuple[str, list[str]]]:
    """``["section.key=v1,v2", ...]`` -> ``[("section.key", ["v1", "v2"]), ...]`` (order kept)."""
    grid: list[tuple[str, list[str]]] = []
    for item in items or []:
        if "=" not in item:
            raise UserError(f"--grid {item!r}: expected section.key=v1,v2,...")
        key, values_s = (s.strip() for s in item.split("=", 1))
        if key.count(".") != 1 or not all(key.split(".")):
            raise UserError(f"--grid {item!r}: expected section.key=v1,v2,...")
        if key == "run.seed":
            raise UserError("--grid run.seed: seeds come from --seeds / --base-seed")
        if any(key == k for k, _ in grid):
            raise UserError(f"--grid {key} given twice")
        values = [v.strip() for v in values_s.split(",")]
        if not values or any(not v for v in values):
            raise UserError(f"--grid {item!r}: empty value")
        grid.append((key, values))
    return grid


_UNSAFE = re.compile(r"[^A-Za-z0-9.+-]+")


def _safe(text: str) -> str:
    return _UNSAFE.sub("_", text).strip("_") or "_"


def _short_hash(text: str) -> str:
    return hashlib.sha1(text.encode()).hexdigest()[:6]


@dataclass(frozen=True)
class Point:
    """One grid point: its assignments, a filesystem-safe label and a short title."""

    index: int
    values: dict[str, str]  # section.key -> the value as given on the command line
    label: str
    title: str


@dataclass(frozen=True)
class PlannedRun:
    name: str
    point: int
    seed_index: int
    seed: int
    cfg: Config


@dataclass
class Sweep:
    out: Path
    base: Config
    grid: list[tuple[str, list[str]]]
    base_seed: int
    seeds: list[int]
    points: list[Point]
    runs: list[PlannedRun]
    run_options: list[str]  # the options that built ``base`` (for the per-run command)

    def run_dir(self, run: PlannedRun) -> Path:
        return child_dir(self.out / RUNS, run.name)

    def spec(self) -> dict[str, Any]:
        return {
            "format": SPEC_FORMAT,
            "grid": [{"key": k, "values": list(v)} for k, v in self.grid],
            "base_seed": self.base_seed,
            "n_seeds": len(self.seeds),
            "seeds": list(self.seeds),
            "base_config": to_dict(self.base),
            "points": [
                {"index": p.index, "label": p.label, "title": p.title, "values": p.values}
                for p in self.points
            ],
            "runs": [
                {
                    "name": r.name,
                    "point": r.point,
                    "seed_index": r.seed_index,
                    "seed": r.seed,
                    "command": self.command(r),
                }
                for r in self.runs
            ],
        }

    def command(self, run: PlannedRun) -> str:
        """The ``mjgoals run`` command that reproduces ``run`` on its own."""
        words = ["mjgoals", "run", *self.run_options]
        for key, value in self.points[run.point].values.items():
            words += ["--set", f"{key}={value}"]
        words += ["--seed", str(run.seed), "--out", str(self.run_dir(run))]
        return shlex.join(words)


def plan_sweep(
    out: Path,
    base: Config,
    *,
    seeds: int,
    base_seed: int = 0,
    grid: list[tuple[str, list[str]]] | None = None,
    run_options: list[str] | None = None,
) -> Sweep:
    """Resolve every (grid point x seed) into a validated config and a stable run name."""
    grid = list(grid or [])
    base = dataclasses.replace(base, run=dataclasses.replace(base.run, seed=0))
    seed_list = derive_seeds(base_seed, seeds)
    points: list[Point] = []
    point_cfgs: list[Config] = []
    seen: dict[str, int] = {}
    for index, combo in enumerate(itertools.product(*(values for _, values in grid))):
        values = {key: value for (key, _), value in zip(grid, combo, strict=True)}
        sets = [f"{k}={v}" for k, v in values.items()]
        try:
            cfg = load_config(sets=sets, base=base)
        except ConfigError as exc:
            raise ConfigError(f"--grid {', '.join(sets)}: {exc}") from None
        canon = json.dumps(to_dict(cfg), sort_keys=True)
        if canon in seen:
            raise UserError(
                f"--grid: points {points[seen[canon]].title!r} and {', '.join(sets)!r} are "
                "the same config"
            )
        seen[canon] = index
        if values:
            label = "__".join(f"{_safe(k)}-{_safe(v)}" for k, v in values.items())
            title = ", ".join(f"{k.split('.', 1)[1]}={v}" for k, v in values.items())
        else:
            label, title = "base", "base config"
        if len(label) > 80:
            label = label[:73] + "-" + _short_hash(label)
        points.append(Point(index, values, label, title))
        point_cfgs.append(cfg)
    # sanitising may merge distinct values (a/b and a_b): disambiguate by a hash of the values
    labels = [p.label for p in points]
    for i, p in enumerate(points):
        if labels.count(p.label) > 1:
            tag = _short_hash(json.dumps(p.values, sort_keys=True))
            points[i] = dataclasses.replace(p, label=f"{p.label}-{tag}")
    width = max(2, len(str(seeds - 1)))
    runs = []
    for p, cfg in zip(points, point_cfgs, strict=True):
        for i, seed in enumerate(seed_list):
            run_cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, seed=seed))
            runs.append(PlannedRun(f"{p.label}__seed{i:0{width}d}", p.index, i, seed, run_cfg))
    return Sweep(Path(out), base, grid, base_seed, seed_list, points, runs, run_options or [])


def _normalised(data: Any) -> Any:
    return json.loads(json.dumps(data))


def check_spec(sweep: Sweep) -> bool:
    """Whether ``sweep.out`` already holds this sweep (True) or is free for it (False);
    a UserError if it holds another sweep or anything else. Reads only."""
    path = sweep.out / SPEC
    if path.exists():
        old = read_spec(sweep.out)
        spec = _normalised(sweep.spec())
        differ = [k for k in SPEC_IDENTITY if old.get(k) != spec.get(k)]
        if differ:
            raise UserError(
                f"{sweep.out} holds a different sweep ({', '.join(differ)} differ); "
                "re-run with the same options or use another --out"
            )
        return True
    if sweep.out.exists() and not sweep.out.is_dir():
        raise UserError(f"--out {sweep.out} exists and is not a directory")
    if sweep.out.exists() and not is_empty_dir(sweep.out) and marker_kind(sweep.out) != "sweep":
        raise UserError(f"{sweep.out} is not empty and is not a sweep directory")
    return False


def write_spec(sweep: Sweep, command: list[str] | None = None) -> None:
    """Write the marker, ``runs/`` and ``sweep_spec.json`` of a new sweep directory."""
    sweep.out.mkdir(parents=True, exist_ok=True)
    write_marker(sweep.out, "sweep")
    (sweep.out / RUNS).mkdir(exist_ok=True)
    spec = _normalised(sweep.spec())
    spec["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    spec["command"] = command
    write_json(sweep.out / SPEC, spec)


def write_or_check_spec(sweep: Sweep, command: list[str] | None = None) -> None:
    """Write ``sweep_spec.json``; if one exists it must describe the same sweep."""
    if not check_spec(sweep):
        write_spec(sweep, command)


def read_spec(sweep_dir: Path) -> dict[str, Any]:
    """``sweep_spec.json`` of ``sweep_dir``; a one-line UserError if missing or corrupt."""
    path = Path(sweep_dir) / SPEC
    if not path.is_file():
        raise UserError(f"{sweep_dir} is not a sweep directory (no {SPEC})")
    return read_json(path)  # the reader layer: a regular file, bounded, a JSON object


def spec_run_dir(sweep_dir: Path, name: Any) -> Path:
    """The run directory of a run ``name`` read from a spec: inside ``sweep_dir/runs``, or a
    one-line UserError (no ``..``, no absolute paths, no separators)."""
    return child_dir(Path(sweep_dir) / RUNS, name, what=f"{SPEC}: run name")
