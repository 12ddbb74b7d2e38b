"""Equal tuning on the development set (docs/compare.md, "Tuning").

``mjgoals tune --agents A,B --mode M --timesteps T --out DIR`` gives every agent the same
budget: ``B`` configurations (default :data:`DEFAULT_BUDGET`) drawn by seeded random search,
without repetition, from the agent's search space (:data:`SEARCH_SPACES`, one table per agent
in ``mjgoals/compare/search_spaces.toml``, or ``--spaces FILE``), each run on the same
development seeds (``SeedSequence(dev_base_seed).spawn(n)``, ``dev_base_seed >=``
:data:`DEV_BASE_SEED`; the test seeds of ``mjgoals compare --tuned`` come from base seeds below
it) with ``benchmark.set = "dev"``. Each configuration is scored by :data:`CRITERION`, the
seed-mean area under its dev-set success curve on the log-timestep axis
(:func:`mjgoals.compare.stats.auc_log_timesteps`); ties go to the higher seed-mean final
success, then to the configuration drawn first. The best configuration per agent is chosen;
everything goes to ``DIR/tune.json`` and ``DIR/tune.md``.

The runs are one sweep (:mod:`mjgoals.sweep`): one point per (agent, configuration), named
``<agent>__cNN``, paired by seed; resumable, plan-checked and runnable on the local or Ray
backend like any sweep. ``mjgoals compare --tuned DIR/tune.json`` then runs each agent with
its chosen settings on the test seeds and the test set (:func:`read_tuned`,
:func:`with_point_settings`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.resources
import json
import math
import sys
import tomllib
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjgoals.compare.aggregate import RunRef, aggregate_runs, log_axis_numbers
from mjgoals.compare.plan import RESERVED, CompareOptions, base_config, parse_agents
from mjgoals.compare.stats import auc_log_timesteps
from mjgoals.config import (
    Config,
    ConfigError,
    load_config,
    parse_set,
    recall_setting_applies,
    to_dict,
)
from mjgoals.errors import UserError
from mjgoals.run.rundir import (
    MAX_JSON_BYTES,
    atomic_write_bytes,
    parse_json,
    read_regular,
    write_json,
)
from mjgoals.sweep import PlannedRun, Point, Sweep, derive_seeds, read_spec, run_sweep

TUNE_FORMAT = "mjgoals-tune/1"
TUNE_JSON = "tune.json"
TUNE_MD = "tune.md"
SEARCH_SPACES = "search_spaces.toml"  # package data of mjgoals.compare
DEFAULT_BUDGET = 8
MAX_BUDGET = 1000
DEFAULT_DEV_SEEDS = 3
#: development base seeds are >= this, test base seeds (``mjgoals compare --tuned``) below it
DEV_BASE_SEED = 1000
#: the selection criterion: seed-mean area under the dev-set success curve, log-timestep axis
CRITERION = "auc_log_timesteps"
CRITERION_TEXT = (
    "seed-mean area under the development-set success curve on the log-timestep axis "
    "(success averaged over log10 timesteps from 1,000 to T, 0-1); ties: higher seed-mean "
    "final success, then the configuration drawn first"
)
#: config sections the paper's trial loop reads (intrinsic-goals, uniform-goals, random)
PAPER_SECTIONS = ("goal_generator", "goal_selector", "motor_controller", "predictor")
#: config sections an agent's settings live in (a knob elsewhere would change nothing)
AGENT_SECTIONS: dict[str, tuple[str, ...]] = {
    "babbling": ("babbling",),
    "knowledge": ("knowledge",),
    "rl": ("rl",),
    "goal-babbling": ("goal_babbling",),
}
#: settings no search space may hold: the body, the measuring instrument and the run length
#: are the same for every agent (and the comparison sets the rest itself)
FIXED_SECTIONS = ("body", "touch", "benchmark", "run", "agent")
MAX_SPACE_BYTES = 1 << 20


@dataclass(frozen=True)
class SearchSpace:
    """One agent's search space: ``knobs`` ((``section.key``, candidate values as ``--set``
    strings), ...) in the order declared; its configurations are their product."""

    agent: str
    knobs: tuple[tuple[str, tuple[str, ...]], ...]

    @property
    def size(self) -> int:
        """How many configurations the space holds (the product of the value counts)."""
        return math.prod(len(values) for _, values in self.knobs)

    def configuration(self, index: int) -> dict[str, str]:
        """Configuration ``index`` (0 <= index < size) of the product, the last knob fastest:
        ``{"section.key": value}``."""
        if not 0 <= index < self.size:
            raise ValueError(f"configuration {index} outside 0..{self.size - 1}")
        out: dict[str, str] = {}
        for key, values in reversed(self.knobs):
            index, k = divmod(index, len(values))
            out[key] = values[k]
        return dict(reversed(list(out.items())))


def _set_text(value: Any) -> str:
    """A TOML scalar as the ``--set`` word that gives it back."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def agent_applies(agent: str, key: str, value: str) -> str | None:
    """Why ``key = value`` cannot be a knob of ``agent``'s search space (one line), or None."""
    section, _, field = key.partition(".")
    if section in FIXED_SECTIONS or key in RESERVED and section != "recall":
        return f"{key} is not tunable (the same for every agent)"
    if section == "recall":
        if field in ("capacity", "capacity_seed"):
            return f"{key} is not tunable (capacity is a comparison's factor, not a setting)"
        typed: Any = int(value) if field == "capacity" and value.isdigit() else value
        return recall_setting_applies(agent, field, typed)
    own = AGENT_SECTIONS.get(agent, PAPER_SECTIONS)
    if section not in own:
        return f"{key} is not a setting of agent {agent} (its sections: {', '.join(own)}, recall)"
    return None


def spaces_text(path: Path | str | None = None) -> bytes:
    """The bytes of the search-space file ``path`` (None: the shipped one)."""
    if path is None:
        return importlib.resources.files("mjgoals.compare").joinpath(SEARCH_SPACES).read_bytes()
    data = read_regular(Path(path), max_bytes=MAX_SPACE_BYTES)
    if data is None:
        raise UserError(f"--spaces {path}: no such file")
    return data


def parse_spaces(data: bytes, *, where: str = SEARCH_SPACES) -> dict[str, SearchSpace]:
    """The search spaces of a TOML text ``data``: one table per agent (a known agent), each key
    ``section.key`` a setting of that agent (:func:`agent_applies`) with a non-empty list of
    distinct scalar values, each valid for the agent's config. A one-line UserError naming
    ``where``, the agent and the key otherwise."""
    try:
        raw = tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError) as exc:
        raise UserError(f"{where}: not a TOML file ({' '.join(str(exc).split())})") from None
    from mjgoals.agents import AGENTS

    spaces: dict[str, SearchSpace] = {}
    for agent, table in raw.items():
        if agent not in AGENTS:
            raise UserError(f"{where}: [{agent}] is not an agent (known: {', '.join(AGENTS)})")
        if not isinstance(table, dict) or not table:
            raise UserError(f"{where}: [{agent}] must be a table of section.key = [values]")
        base = load_config(sets=[f"agent.name={agent}"])
        knobs = []
        for key, values in table.items():
            name = f"{where}: [{agent}] {key}"
            if key.count(".") != 1 or not all(key.split(".")):
                raise UserError(f"{name}: expected a section.key name")
            if not isinstance(values, list) or not values:
                raise UserError(f"{name}: expected a non-empty list of values")
            if any(isinstance(v, dict | list) for v in values):
                raise UserError(f"{name}: values must be numbers, strings or booleans")
            words = tuple(_set_text(v) for v in values)
            if len(set(words)) != len(words):
                raise UserError(f"{name}: a value given twice")
            for word in words:
                why = agent_applies(agent, key, word)
                if why:
                    raise UserError(f"{name}: {why}")
                try:
                    load_config(sets=[f"{key}={word}"], base=base)
                except ConfigError as exc:
                    raise UserError(f"{name} = {word}: {exc}") from None
            knobs.append((key, words))
        spaces[agent] = SearchSpace(agent, tuple(knobs))
    return spaces


def load_spaces(path: Path | str | None = None) -> tuple[dict[str, SearchSpace], str]:
    """The search spaces of ``path`` (None: the shipped file) and the file's sha256."""
    data = spaces_text(path)
    return parse_spaces(data, where=str(path) if path else SEARCH_SPACES), sha256(data)


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def draw_configurations(space: SearchSpace, budget: int, *, search_seed: int) -> list[int]:
    """The ``budget`` configurations (indices into ``space``'s product, in drawing order) the
    seeded random search gives ``space``: distinct, drawn uniformly without replacement by a
    generator seeded with (``search_seed``, crc32 of the agent's name), so an agent's draw
    does not depend on the other agents. A one-line UserError if the space is smaller."""
    check_budget(budget)
    if space.size < budget:
        raise UserError(
            f"search space of {space.agent} holds {space.size} configurations, fewer than the "
            f"budget {budget}"
        )
    rng = np.random.default_rng([int(search_seed), zlib.crc32(space.agent.encode())])
    return [int(i) for i in rng.choice(space.size, size=budget, replace=False)]


def check_budget(budget: Any) -> None:
    if isinstance(budget, bool) or not isinstance(budget, int) or not 1 <= budget <= MAX_BUDGET:
        raise UserError(f"--budget must be an integer in [1, {MAX_BUDGET}], got {budget!r}")


@dataclass(frozen=True)
class TuneOptions:
    """What a tune is: agents, budget, development seeds, search seed, mode, length."""

    agents: tuple[str, ...]
    mode: str
    timesteps: int
    budget: int = DEFAULT_BUDGET
    dev_seeds: int = DEFAULT_DEV_SEEDS
    dev_base_seed: int = DEV_BASE_SEED
    search_seed: int = 0
    evaluations: int = 10
    sets: tuple[str, ...] = ()
    spaces: str | None = None  # a search-space file; None: the shipped one

    def compare_options(self) -> CompareOptions:
        """The comparison options of the runs (before the agents' configurations)."""
        return CompareOptions(
            agents=self.agents,
            seeds=self.dev_seeds,
            mode=self.mode,
            timesteps=self.timesteps,
            base_seed=self.dev_base_seed,
            evaluations=self.evaluations,
            sets=(*self.sets, "benchmark.set=dev"),
        )


def _check_sets(sets: tuple[str, ...], *, owner: str) -> None:
    for section, keys in parse_set(list(sets)).items():
        for key in keys:
            if f"{section}.{key}" == "benchmark.set":
                raise UserError(f"--set benchmark.set: set by {owner}")


def plan_tune(out: Path, opts: TuneOptions) -> tuple[Sweep, dict[str, Any]]:
    """The tune's sweep (one point ``<agent>__cNN`` per agent and drawn configuration, the
    development seeds) and its plan: budget, seeds, spaces and each agent's configurations."""
    parse_agents(",".join(opts.agents))
    check_budget(opts.budget)
    if not 0 <= opts.search_seed < 2**32:
        raise UserError(f"--search-seed must be in [0, 2**32), got {opts.search_seed}")
    if opts.dev_base_seed < DEV_BASE_SEED:
        raise UserError(
            f"--dev-base-seed must be >= {DEV_BASE_SEED} (base seeds below it are the test "
            f"seeds), got {opts.dev_base_seed}"
        )
    _check_sets(opts.sets, owner="the tune (the development set)")
    spaces, digest = load_spaces(opts.spaces)
    missing = [a for a in opts.agents if a not in spaces]
    if missing:
        raise UserError(
            f"no search space for {', '.join(missing)} in {opts.spaces or SEARCH_SPACES}"
        )
    copts = opts.compare_options()
    base = base_config(copts)
    seeds = derive_seeds(opts.dev_base_seed, opts.dev_seeds)
    configurations: dict[str, list[dict[str, Any]]] = {}
    points: list[Point] = []
    point_cfgs: list[Config] = []
    for agent in opts.agents:
        space = spaces[agent]
        drawn = draw_configurations(space, opts.budget, search_seed=opts.search_seed)
        configurations[agent] = []
        for k, index in enumerate(drawn):
            settings = space.configuration(index)
            label = f"{agent}__c{k:02d}"
            values = {"agent.name": agent, **settings}
            sets = [f"{key}={v}" for key, v in values.items()]
            try:
                cfg = load_config(sets=sets, base=base)
            except ConfigError as exc:
                raise UserError(f"search space of {agent}, {', '.join(sets[1:])}: {exc}") from None
            title = ", ".join([agent, *(f"{key}={v}" for key, v in settings.items())])
            points.append(Point(len(points), values, label, title))
            point_cfgs.append(cfg)
            configurations[agent].append({"label": label, "index": index, "settings": settings})
    sweep = _sweep_of(Path(out), base, opts.dev_base_seed, seeds, points, point_cfgs, copts)
    plan = {
        "budget": opts.budget,
        "search_seed": opts.search_seed,
        "dev_seeds": {"base_seed": opts.dev_base_seed, "n": len(seeds), "seeds": seeds},
        "test_seeds": (
            f"mjgoals compare --tuned: base seeds 0..{DEV_BASE_SEED - 1} (default 0), "
            "checked disjoint from the development seeds"
        ),
        "spaces": {a: {key: list(values) for key, values in spaces[a].knobs} for a in opts.agents},
        "space_sizes": {a: spaces[a].size for a in opts.agents},
        "spaces_file": opts.spaces or f"mjgoals/compare/{SEARCH_SPACES}",
        "spaces_sha256": digest,
        "configurations": configurations,
    }
    return sweep, plan


def _sweep_of(
    out: Path,
    base: Config,
    base_seed: int,
    seeds: list[int],
    points: list[Point],
    point_cfgs: list[Config],
    copts: CompareOptions,
) -> Sweep:
    """A sweep of explicit ``points`` (not a grid's product), every one on every seed."""
    width = max(2, len(str(len(seeds) - 1)))
    runs = []
    for p, cfg in zip(points, point_cfgs, strict=True):
        for i, seed in enumerate(seeds):
            run_cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, seed=seed))
            runs.append(PlannedRun(f"{p.label}__seed{i:0{width}d}", p.index, i, seed, run_cfg))
    base = dataclasses.replace(base, run=dataclasses.replace(base.run, seed=0))
    agents = list(dict.fromkeys(p.values["agent.name"] for p in points))
    return Sweep(
        out, base, [("agent.name", agents)], base_seed, seeds, points, runs, copts.run_options()
    )


def check_points(sweep: Sweep) -> None:
    """A one-line UserError if ``sweep.out`` holds a sweep whose points (their settings) are
    not this sweep's: the spec's identity covers the grid, seeds and base config, not the
    per-point settings of a tune or a tuned comparison."""
    if not (sweep.out / "sweep_spec.json").is_file():
        return
    old = read_spec(sweep.out).get("points")
    new = json.loads(json.dumps(sweep.spec()["points"]))
    if old != new:
        raise UserError(
            f"{sweep.out} holds a sweep with other configurations (search spaces, budget, "
            "search seed or tuned settings differ); re-run with the same options or use "
            "another --out"
        )


def score_tune(
    sweep: Sweep, plan: dict[str, Any], *, errors: dict[str, str] | None = None
) -> dict[str, dict[str, Any]]:
    """Per agent: every configuration's dev-set scores (per seed and seed-mean log-AUC and
    final success, from its run directories; None where a run is not usable) and the chosen
    one (``None`` if no configuration has every seed's score)."""
    base = sweep.base
    by_label = {p.label: p for p in sweep.points}
    out: dict[str, dict[str, Any]] = {}
    for agent, confs in plan["configurations"].items():
        rows = []
        for conf in confs:
            point = by_label[conf["label"]]
            runs = [r for r in sweep.runs if r.point == point.index]
            refs = [RunRef(r.name, sweep.run_dir(r), agent, r.seed_index, r.seed) for r in runs]
            numbers = aggregate_runs(
                refs,
                agents=[agent],
                timesteps=base.run.timesteps,
                evaluations=base.benchmark.evaluations,
                errors=errors,
                planned={r.name: r.cfg for r in runs},
                schedule=base.benchmark.schedule,
            )[agent]
            per_seed = numbers["benchmark_success"]["per_seed"]
            seeds = {
                s: {
                    "auc_log_timesteps": auc_log_timesteps(numbers["timesteps"], curve),
                    "final_success": float(curve[-1]),
                }
                for s, curve in per_seed.items()
            }
            complete = not numbers["failed"] and len(seeds) == len(runs)
            axis = log_axis_numbers(numbers) if seeds else {}
            auc = axis.get("auc_log_timesteps_mean")
            final = numbers["summary"]["final_success_mean"]
            rows.append(
                {
                    **conf,
                    "runs": [r.name for r in runs],
                    "per_seed": seeds,
                    "auc_log_timesteps": auc if complete else None,
                    "final_success": final if complete else None,
                    "failed": numbers["failed"],
                }
            )
        scored = [r for r in rows if r["auc_log_timesteps"] is not None]
        chosen = None
        if scored:
            best = max(
                scored,
                key=lambda r: (r["auc_log_timesteps"], r["final_success"], -rows.index(r)),
            )
            chosen = {k: best[k] for k in ("label", "index", "settings")} | {
                "auc_log_timesteps": best["auc_log_timesteps"],
                "final_success": best["final_success"],
            }
        out[agent] = {"configurations": rows, "chosen": chosen}
    return out


def tune_data(
    sweep: Sweep,
    plan: dict[str, Any],
    *,
    errors: dict[str, str] | None = None,
    command: list[str] | None = None,
) -> dict[str, Any]:
    """``tune.json``'s content."""
    base = sweep.base
    agents = score_tune(sweep, plan, errors=errors)
    return {
        "format": TUNE_FORMAT,
        "command": command,
        "mode": base.body.mode,
        "timesteps": base.run.timesteps,
        "schedule": base.benchmark.schedule,
        "evaluations": base.benchmark.evaluations,
        "benchmark": {
            "version": base.benchmark.version,
            "set": base.benchmark.set,
            "starts": base.benchmark.starts,
        },
        "base_config": to_dict(base),
        "criterion": {"name": CRITERION, "what": CRITERION_TEXT},
        **{k: v for k, v in plan.items() if k != "configurations"},
        "complete": all(c["chosen"] is not None for c in agents.values())
        and all(not r["failed"] for c in agents.values() for r in c["configurations"]),
        "agents": agents,
    }


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def tune_markdown(data: dict[str, Any]) -> str:
    """``tune.md``: the budget, seeds, criterion, and per agent every configuration's score
    with the chosen one marked."""
    dev = data["dev_seeds"]
    lines = [
        "# Tuning on the development set",
        "",
        f"Mode {data['mode']}, {data['timesteps']:,} timesteps per run, benchmark "
        f"v{data['benchmark']['version']} **development set** (starts: "
        f"{data['benchmark']['starts']}), schedule {data['schedule']}.",
        "",
        f"Budget: **{data['budget']} configurations per agent** x {dev['n']} development "
        f"seed(s) (SeedSequence({dev['base_seed']}).spawn({dev['n']}): "
        f"{', '.join(map(str, dev['seeds']))}), drawn without repetition by seeded random "
        f"search (search seed {data['search_seed']}) from {data['spaces_file']} (sha256 "
        f"{data['spaces_sha256'][:12]}).",
        "",
        f"Criterion: {data['criterion']['what']}.",
        "",
        f"Test seeds: {data['test_seeds']}; reported numbers come from `mjgoals compare "
        "--tuned tune.json` on the test set, not from this table.",
    ]
    for agent, a in data["agents"].items():
        space = data["spaces"][agent]
        keys = list(space)
        described = "; ".join(f"{k} in {{{', '.join(space[k])}}}" for k in keys)
        lines += [
            "",
            f"## {agent}",
            "",
            f"Space: {described} ({data['space_sizes'][agent]} configurations).",
            "",
            "| configuration | " + " | ".join(keys) + " | log-AUC (dev) | final success (dev) |",
            "|---|" + "---|" * len(keys) + "---|---|",
        ]
        chosen = (a["chosen"] or {}).get("label")
        for r in a["configurations"]:
            mark = " **chosen**" if r["label"] == chosen else ""
            cells = " | ".join(r["settings"][k] for k in keys)
            lines.append(
                f"| {r['label']}{mark} | {cells} | {_num(r['auc_log_timesteps'])} | "
                f"{_num(r['final_success'])} |"
            )
        if chosen is None:
            lines += ["", "No configuration has a score on every development seed: none chosen."]
        for r in a["configurations"]:
            for f in r["failed"]:
                lines.append(f"\n- {r['label']}: run {f['name']} not used: {f['error']}")
    return "\n".join(lines) + "\n"


def write_tune(out: Path, data: dict[str, Any]) -> dict[str, Path]:
    """Write ``tune.json`` and ``tune.md`` into the tune directory ``out``."""
    paths = {"json": Path(out) / TUNE_JSON, "md": Path(out) / TUNE_MD}
    write_json(paths["json"], data)
    atomic_write_bytes(paths["md"], tune_markdown(data).encode())
    return paths


def run_tune(
    out: Path,
    opts: TuneOptions,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    command: list[str] | None = None,
    echo: bool = True,
) -> dict[str, Any]:
    """Run (or resume) every configuration x development seed, score them, choose the best
    per agent and write ``tune.json`` / ``tune.md``. Returns ``tune.json``'s content."""
    sweep, plan = plan_tune(Path(out), opts)
    check_points(sweep)
    agg = run_sweep(
        sweep,
        backend=backend,
        workers=workers,
        address=address,
        progress=progress,
        command=command,
        echo=False,
    )
    errors = {r["name"]: r["error"] for r in agg["runs"] if r.get("error")}
    data = tune_data(sweep, plan, errors=errors, command=command)
    paths = write_tune(sweep.out, data)
    if echo:
        inv = agg["invocation"]
        print(
            f"tune: {inv['runs_executed']} of {len(sweep.runs)} run(s) executed now, the "
            f"others already finished ({inv['wall_seconds']:.1f} s)"
        )
        for agent, a in data["agents"].items():
            c = a["chosen"]
            if c is None:
                print(f"tune: {agent}: none chosen (no configuration scored on every seed)")
            else:
                settings = ", ".join(f"{k}={v}" for k, v in c["settings"].items())
                print(
                    f"tune: {agent}: {c['label']} ({settings}): log-AUC "
                    f"{c['auc_log_timesteps']:.3f}, final {c['final_success']:.3f} (dev)"
                )
        print(f"tune: {paths['json']}, {paths['md']}", file=sys.stdout)
    return data


# ------------------------------------------------------------- compare --tuned: the test side
@dataclass(frozen=True)
class Tuned:
    """A ``tune.json`` read for ``mjgoals compare --tuned``: its path, its sha256, the mode it
    was tuned in, the development seeds and each agent's chosen settings."""

    path: str
    sha256: str
    mode: str
    dev_seeds: tuple[int, ...]
    chosen: dict[str, dict[str, str]]
    timesteps: int | None = None  # the tune's run length (the comparison may use another)

    def record(self, agents: tuple[str, ...]) -> dict[str, Any]:
        """What compare.json records of it."""
        return {
            "path": self.path,
            "sha256": self.sha256,
            "mode": self.mode,
            "timesteps": self.timesteps,
            "dev_seeds": list(self.dev_seeds),
            "chosen": {a: self.chosen[a] for a in agents},
        }


def read_tuned(path: Path | str) -> Tuned:
    """``tune.json`` at ``path`` for a tuned comparison; a one-line UserError if it is not one,
    or some agent has no chosen configuration."""
    path = Path(path)
    data_bytes = read_regular(path, max_bytes=MAX_JSON_BYTES)
    if data_bytes is None:
        raise UserError(f"--tuned {path}: no such file")
    data = parse_json(data_bytes, path)
    if not isinstance(data, dict) or data.get("format") != TUNE_FORMAT:
        raise UserError(f"--tuned {path}: not a tune.json (no format {TUNE_FORMAT!r})")
    try:
        agents = data["agents"]
        chosen = {}
        for agent, a in agents.items():
            c = a.get("chosen")
            if c is None:
                raise UserError(f"--tuned {path}: {agent} has no chosen configuration")
            chosen[str(agent)] = {str(k): str(v) for k, v in c["settings"].items()}
        dev = tuple(int(s) for s in data["dev_seeds"]["seeds"])
        mode = str(data["mode"])
        timesteps = data.get("timesteps")
        timesteps = int(timesteps) if isinstance(timesteps, int) else None
    except (KeyError, TypeError, ValueError, AttributeError):
        raise UserError(f"--tuned {path}: tune.json is corrupt") from None
    return Tuned(str(path), sha256(data_bytes), mode, dev, chosen, timesteps)


def with_point_settings(sweep: Sweep, settings: dict[str, dict[str, str]]) -> Sweep:
    """``sweep`` (a grid over ``agent.name``) with each agent's point and runs also set to
    ``settings[agent]`` (``{"section.key": value}``): its point's values, its configs and so
    its runs' commands. A one-line UserError if a setting is not valid for the agent."""
    points, cfgs = [], {}
    for p in sweep.points:
        agent = p.values["agent.name"]
        extra = settings.get(agent, {})
        values = {**p.values, **extra}
        run0 = next(r for r in sweep.runs if r.point == p.index)
        sets = [f"{k}={v}" for k, v in extra.items()]
        try:
            cfg = load_config(sets=sets, base=run0.cfg)
        except ConfigError as exc:
            raise UserError(f"tuned settings of {agent} ({', '.join(sets)}): {exc}") from None
        points.append(dataclasses.replace(p, values=values))
        cfgs[p.index] = cfg
    runs = [
        dataclasses.replace(
            r, cfg=dataclasses.replace(cfgs[r.point], run=dataclasses.replace(r.cfg.run))
        )
        for r in sweep.runs
    ]
    return dataclasses.replace(sweep, points=points, runs=runs)


def spec_point_settings(spec: dict[str, Any]) -> dict[str, dict[str, str]]:
    """Per agent, the settings besides ``agent.name`` of its point in a sweep spec (a tuned
    comparison's chosen settings; empty for a plain comparison)."""
    out: dict[str, dict[str, str]] = {}
    for p in spec.get("points") or []:
        values = p.get("values") if isinstance(p, dict) else None
        if isinstance(values, dict) and "agent.name" in values:
            extra = {str(k): str(v) for k, v in values.items() if k != "agent.name"}
            if extra:
                out[str(values["agent.name"])] = extra
    return out


def tuned_sweep(sweep: Sweep, opts: CompareOptions) -> Sweep:
    """The comparison's sweep ``sweep`` with each agent's settings chosen by ``opts.tuned``
    (a tune.json). Refused in one line: another mode than the tune's, an agent it did not
    tune, a base seed of the development range, a test seed that is a development seed,
    a ``--set`` of a tuned setting, or ``--factor`` (its arms would override the tuned
    recall settings)."""
    assert opts.tuned is not None
    tuned = read_tuned(opts.tuned)
    where = f"--tuned {opts.tuned}"
    if tuned.mode != opts.mode:
        raise UserError(f"{where} was tuned in {tuned.mode} mode, not {opts.mode}")
    missing = [a for a in opts.agents if a not in tuned.chosen]
    if missing:
        raise UserError(f"{where} has no chosen settings for {', '.join(missing)}")
    if opts.base_seed >= DEV_BASE_SEED:
        raise UserError(
            f"--base-seed {opts.base_seed} is a development base seed (>= {DEV_BASE_SEED}); "
            "a tuned comparison reports test seeds"
        )
    shared = sorted(set(sweep.seeds) & set(tuned.dev_seeds))
    if shared:
        raise UserError(f"{where}: test seed(s) {shared[:3]} are development seeds of the tune")
    if opts.factors:
        raise UserError("--factor cannot be combined with --tuned (its arms set recall itself)")
    given = {f"{s}.{k}" for s, keys in parse_set(list(opts.sets)).items() for k in keys}
    for agent in opts.agents:
        clash = sorted(given & set(tuned.chosen[agent]))
        if clash:
            raise UserError(f"--set {clash[0]}: chosen for {agent} by {where}")
    return with_point_settings(sweep, {a: tuned.chosen[a] for a in opts.agents})


def benchmark_record(cfg: Config) -> dict[str, Any]:
    """The benchmark a comparison's runs evaluated (from its base config ``cfg``): version,
    set and starts, and ``reported_as``: "test" only for version 2's test set."""
    b = cfg.benchmark
    if b.version == 1:
        return {"version": 1, "set": None, "starts": "rest", "reported_as": "v1 (no test set)"}
    return {
        "version": b.version,
        "set": b.set,
        "starts": b.starts,
        "reported_as": "test" if b.set == "test" else "development (not test numbers)",
    }


def set_label(data: dict[str, Any]) -> str:
    """One line saying which target set a comparison's (compare.json ``data``) numbers are
    on, and whether they may be reported as test numbers."""
    b = data.get("benchmark") or {}
    tuned = data.get("tuned")
    chose = f"; settings chosen by {tuned['path']} (sha256 {tuned['sha256'][:12]})" if tuned else ""
    if b.get("version") == 1:
        return f"benchmark v1 (the shipped targets): no held-out test set{chose}"
    if b.get("set") == "test":
        return f"benchmark v{b.get('version')}, test set: test numbers{chose}"
    return (
        f"benchmark v{b.get('version')}, development set: for choosing settings, NOT test "
        f"numbers (report a comparison run with --tuned, on the test set){chose}"
    )


def set_label_markdown(data: dict[str, Any]) -> str:
    """The line of compare.md under its title: :func:`set_label`, and for a tuned
    comparison each agent's chosen settings."""
    lines = [f"**Target set:** {set_label(data)}."]
    tuned = data.get("tuned")
    for agent, settings in (data.get("agent_settings") or {}).items():
        text = ", ".join(f"`{k} = {v}`" for k, v in settings.items())
        by = " (tuned)" if tuned else ""
        lines.append(f"- {agent}{by}: {text}")
    return "\n".join(lines)
