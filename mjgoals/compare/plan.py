"""Planning and running a comparison: a sweep over ``agent.name`` (docs/compare.md).

``mjgoals compare --agents A,B --seeds N --mode M --timesteps T --out DIR`` is the sweep with the
grid ``agent.name = A,B``, ``N`` seeds from ``--base-seed`` (seed ``i`` is the same run seed for
every agent: the agents are paired by seed), and the base config ``body.mode = M``,
``run.timesteps = T``, ``run.stop_when_converged = false`` (every run learns for exactly ``T``
timesteps) and ``benchmark.evaluations = E``. It is run by :func:`mjgoals.sweep.run_sweep`, so
it has the sweep's semantics: a re-run of the same command skips finished runs and resumes
interrupted ones, a different command on the same DIR is refused, and DIR is locked while it
runs. Then the comparison is aggregated from the run directories and written beside them.
"""

from __future__ import annotations

import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mjgoals.agents import AGENTS, PAPER_AGENTS, agent_class
from mjgoals.body import body_record
from mjgoals.compare.aggregate import (
    ALIGNMENT,
    COMPARE_CSV,
    COMPARE_FORMAT,
    COMPARE_JSON,
    COMPARE_MD,
    FIG_COVERAGE,
    FIG_SUCCESS,
    TABLE_COLUMNS,
    RunRef,
    aggregate_runs,
    nominal_points,
    table_rows,
)
from mjgoals.compare.stats import comparison_statistics, seeds_warning
from mjgoals.config import Config, ConfigError, from_dict, load_config, parse_set
from mjgoals.errors import UserError
from mjgoals.run.rundir import RunDir, atomic_write_bytes, run_status, write_json, write_table
from mjgoals.sweep import Sweep, plan_sweep, read_spec, run_sweep, spec_run_dir

DEFAULT_EVALUATIONS = 10
#: ``--set`` keys a comparison sets itself (key -> the option that sets it)
RESERVED = {
    "agent.name": "--agents",
    "run.seed": "--seeds / --base-seed",
    "body.mode": "--mode",
    "run.timesteps": "--timesteps",
    "run.trials": "--timesteps",
    "run.stop_when_converged": "the comparison (always false)",
    "benchmark.evaluations": "--evaluations",
    "run.random": "the agent (random)",
    "goal_selector.rule": "the agent (uniform-goals)",
}


@dataclass(frozen=True)
class CompareOptions:
    """What a comparison is: agents (in order), seeds, mode, length and extra settings."""

    agents: tuple[str, ...]
    seeds: int
    mode: str
    timesteps: int
    base_seed: int = 0
    evaluations: int = DEFAULT_EVALUATIONS
    sets: tuple[str, ...] = ()

    def run_options(self) -> list[str]:
        """The ``mjgoals run`` options shared by every run of the comparison."""
        words = ["--mode", self.mode, "--timesteps", str(self.timesteps)]
        for item in (
            "run.stop_when_converged=false",
            f"benchmark.evaluations={self.evaluations}",
            *self.sets,
        ):
            words += ["--set", item]
        return words


def parse_agents(text: str) -> tuple[str, ...]:
    """``"A,B,..."`` -> the agent names, each known, none twice; a one-line UserError otherwise.

    Agents outside the paper's runner are imported here so that a missing optional extra
    (``rl``) or a missing agent module is reported before anything runs."""
    names = tuple(n.strip() for n in str(text).split(","))
    if not text or any(not n for n in names):
        raise UserError(f"--agents {text!r}: expected a comma-separated list of agent names")
    unknown = [n for n in names if n not in AGENTS]
    if unknown:
        raise UserError(
            f"--agents: unknown agent {', '.join(map(repr, unknown))}; "
            f"expected some of {', '.join(AGENTS)}"
        )
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise UserError(f"--agents: {', '.join(twice)} given twice")
    for name in names:
        if name in PAPER_AGENTS:
            continue  # run by the paper's runner, always present
        agent_class(name)  # a UserError naming what is missing
    return names


def base_config(opts: CompareOptions) -> Config:
    """The config every run starts from (before its agent.name and seed)."""
    parsed = parse_set(list(opts.sets))
    for section, keys in parsed.items():
        for key in keys:
            if f"{section}.{key}" in RESERVED:
                raise UserError(
                    f"--set {section}.{key}: set by {RESERVED[f'{section}.{key}']}, not --set"
                )
    if opts.timesteps < 1:
        raise UserError(f"--timesteps must be >= 1, got {opts.timesteps}")
    sets = [
        f"body.mode={opts.mode}",
        f"run.timesteps={opts.timesteps}",
        "run.trials=0",
        "run.stop_when_converged=false",
        f"benchmark.evaluations={opts.evaluations}",
        *opts.sets,
    ]
    cfg = load_config(sets=sets)
    nominal_points(cfg.run.timesteps, cfg.benchmark.evaluations, schedule=cfg.benchmark.schedule)
    return cfg


def plan_compare(out: Path, opts: CompareOptions) -> Sweep:
    """The comparison's sweep: grid ``agent.name = agents``, paired seeds."""
    parse_agents(",".join(opts.agents))  # unknown, repeated or unavailable: refused here
    base = base_config(opts)
    return plan_sweep(
        Path(out),
        base,
        seeds=opts.seeds,
        base_seed=opts.base_seed,
        grid=[("agent.name", list(opts.agents))],
        run_options=opts.run_options(),
    )


def refs_from_spec(sweep_dir: Path, spec: dict[str, Any]) -> tuple[list[str], list[RunRef]]:
    """The agents (grid order) and the planned runs of a comparison's ``sweep_spec.json``."""
    grid = spec.get("grid") or []
    if len(grid) != 1 or not isinstance(grid[0], dict) or grid[0].get("key") != "agent.name":
        raise UserError(f"{sweep_dir} is not a comparison (its sweep grid is not agent.name)")
    agents = [str(a) for a in grid[0].get("values") or []]
    points = {p.get("index"): p for p in spec.get("points") or [] if isinstance(p, dict)}
    refs = []
    for r in spec.get("runs") or []:
        try:
            agent = points[r["point"]]["values"]["agent.name"]
            refs.append(
                RunRef(
                    name=str(r["name"]),
                    path=spec_run_dir(sweep_dir, r["name"]),
                    agent=str(agent),
                    seed_index=int(r["seed_index"]),
                    seed=int(r["seed"]),
                )
            )
        except (KeyError, TypeError, ValueError):
            raise UserError(f"{sweep_dir}/sweep_spec.json is corrupt (a run entry)") from None
    return agents, refs


def aggregate_compare(sweep_dir: Path, *, errors: dict[str, str] | None = None) -> dict[str, Any]:
    """``compare.json``'s content for a comparison directory, from its spec and its run
    directories only."""
    sweep_dir = Path(sweep_dir)
    spec = read_spec(sweep_dir)
    agents, refs = refs_from_spec(sweep_dir, spec)
    try:
        base = from_dict(spec["base_config"])
    except (KeyError, TypeError, ConfigError) as exc:
        raise UserError(f"{sweep_dir}/sweep_spec.json: base_config is not valid ({exc})") from None
    T, E = base.run.timesteps, base.benchmark.evaluations
    planned = _planned_configs(sweep_dir, base, spec, agents)
    per_agent = aggregate_runs(
        refs,
        agents=agents,
        timesteps=T,
        evaluations=E,
        errors=errors,
        planned=planned,
        schedule=base.benchmark.schedule,
    )
    command = spec.get("command")
    return {
        "format": COMPARE_FORMAT,
        "command": command if isinstance(command, list) else None,
        "agents": agents,
        "mode": base.body.mode,
        "timesteps": T,
        "evaluations": E,
        "schedule": base.benchmark.schedule,
        "base_seed": spec.get("base_seed"),
        "seeds": spec.get("seeds"),
        "sensor_layout": base.body.sensor_layout,
        "body": body_record(_sweep_body(refs, base)),
        "complete": all(not a["failed"] for a in per_agent.values()),
        "alignment": ALIGNMENT,
        "per_agent": per_agent,
        "statistics": comparison_statistics(agents, per_agent),
    }


def _sweep_body(refs: list[RunRef], base: Config):
    """The body the sweep's runs ran on: the one the first finished run directory records
    (``RunDir.body``), else the body of the sweep's base config (no run finished yet)."""
    from mjgoals.body import body_from_config

    for ref in refs:
        if run_status(ref.path) == "finished":
            return RunDir(ref.path).body()
    return body_from_config(base)


def _planned_configs(
    sweep_dir: Path, base: Config, spec: dict[str, Any], agents: list[str]
) -> dict[str, Config]:
    """The config each run of the comparison was planned with, by run name (planned again
    from the spec, as :func:`plan_compare` planned it); empty if the spec cannot be planned
    (its runs are then checked by agent, seed, length and evaluations alone)."""
    try:
        sweep = plan_sweep(
            sweep_dir,
            base,
            seeds=int(spec["n_seeds"]),
            base_seed=int(spec["base_seed"]),
            grid=[("agent.name", list(agents))],
        )
    except (KeyError, TypeError, ValueError, UserError):
        return {}
    return {r.name: r.cfg for r in sweep.runs}


def write_compare(sweep_dir: Path, data: dict[str, Any]) -> dict[str, Path]:
    """Write compare.json, compare.csv, the two figures and compare.md into ``sweep_dir``."""
    from mjgoals.compare.figures import fig_coverage, fig_success
    from mjgoals.compare.markdown import markdown

    sweep_dir = Path(sweep_dir)
    planned = {a: len(data["seeds"] or []) for a in data["agents"]}
    paths = {
        "json": sweep_dir / COMPARE_JSON,
        "csv": sweep_dir / COMPARE_CSV,
        "success": sweep_dir / FIG_SUCCESS,
        "coverage": sweep_dir / FIG_COVERAGE,
        "md": sweep_dir / COMPARE_MD,
    }
    write_json(paths["json"], data)
    write_table(paths["csv"], TABLE_COLUMNS, table_rows(data["per_agent"], planned=planned))
    fig_success(data, paths["success"])
    fig_coverage(data, paths["coverage"])
    atomic_write_bytes(paths["md"], markdown(data).encode())
    return paths


def run_compare(
    out: Path,
    opts: CompareOptions,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    command: list[str] | None = None,
    echo: bool = True,
) -> dict[str, Any]:
    """Run (or resume) every agent x seed of the comparison, then aggregate and write it.
    Returns ``{"sweep": sweep.json's content, "compare": compare.json's content}``. With
    ``echo``, fewer seeds than the tests need is said in one line on stderr."""
    sweep = plan_compare(Path(out), opts)
    warning = seeds_warning(opts.seeds)
    if echo and warning:
        print(f"mjgoals compare: warning: {warning}", file=sys.stderr)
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
    data = aggregate_compare(sweep.out, errors=errors)
    paths = write_compare(sweep.out, data)
    if echo:
        from mjgoals.compare.markdown import text_table

        inv = agg["invocation"]
        print(
            f"compare: {inv['runs_executed']} of {len(sweep.runs)} run(s) executed now, "
            f"the others already finished ({inv['wall_seconds']:.1f} s)"
        )
        print(text_table(data))
        for agent, a in data["per_agent"].items():
            for f in a["failed"]:
                print(f"compare: {agent}: run {f['name']} not used: {f['error']}")
        print(f"compare: {paths['json']}, {paths['md']}")
    return {"sweep": agg, "compare": data}


def command_text(data: dict[str, Any]) -> str:
    """The recorded command as one shell line (or a note if none was recorded)."""
    cmd = data.get("command")
    return shlex.join(cmd) if cmd else "(not recorded)"
