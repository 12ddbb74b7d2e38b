"""Planning and running a comparison: a sweep over ``agent.name`` (docs/compare.md).

``mjgoals compare --agents A,B --seeds N --mode M --timesteps T --out DIR`` is the sweep with the
grid ``agent.name = A,B``, ``N`` seeds from ``--base-seed`` (seed ``i`` is the same run seed for
every agent: the agents are paired by seed), and the base config ``body.mode = M``,
``run.timesteps = T``, ``run.stop_when_converged = false`` (every run learns for exactly ``T``
timesteps) and ``benchmark.evaluations = E``. It is run by :func:`mjgoals.sweep.run_sweep`, so
it has the sweep's semantics: a re-run of the same command skips finished runs and resumes
interrupted ones, a different command on the same DIR is refused, and DIR is locked while it
runs. Then the comparison is aggregated from the run directories and written beside them.

Factorial comparisons (``--factor recall.rule=A,B --factor recall.capacity=0,25``): exploration
(the agent) x recall. The runs are the same (one per agent x seed); each arm is an evaluation of
every run's final agent under its recall settings (:func:`mjgoals.run.evaluate.evaluate_recall`,
one ``recall-*.json`` per run and arm in the run's directory), so a factorial costs evaluations,
not runs, and the arms of one agent are paired by construction (docs/compare.md, "Factorial").
"""

from __future__ import annotations

import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mjgoals.agents import AGENT_NOTES, AGENTS, PAPER_AGENTS, agent_class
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
from mjgoals.compare.factorial import FIG_FACTORIAL, factorial_record, recall_class
from mjgoals.compare.stats import comparison_statistics, seeds_warning
from mjgoals.config import (
    RECALL_RULES,
    Config,
    ConfigError,
    from_dict,
    load_config,
    parse_set,
    recall_setting_applies,
)
from mjgoals.errors import UserError
from mjgoals.run.rundir import RunDir, atomic_write_bytes, run_status, write_json, write_table
from mjgoals.sweep import Sweep, plan_sweep, read_spec, run_sweep, spec_run_dir

DEFAULT_EVALUATIONS = 10
#: the settings a factorial comparison may cross with the agents (``--factor KEY=V1,V2``)
FACTOR_KEYS = ("recall.rule", "recall.capacity")
FACTORIAL_JSON = "factorial.json"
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
    "recall.rule": "--factor (the comparison's arms)",
    "recall.capacity": "--factor (the comparison's arms)",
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
    factors: tuple[tuple[str, tuple[str, ...]], ...] = ()
    #: a tune.json (mjgoals.compare.tune): each agent runs with its chosen settings, on the
    #: test set (``benchmark.set = "test"``) and test seeds (base seed < DEV_BASE_SEED)
    tuned: str | None = None

    def all_sets(self) -> tuple[str, ...]:
        """``sets``, and ``benchmark.set=test`` for a tuned comparison."""
        return (*self.sets, "benchmark.set=test") if self.tuned else self.sets

    def run_options(self) -> list[str]:
        """The ``mjgoals run`` options shared by every run of the comparison."""
        words = ["--mode", self.mode, "--timesteps", str(self.timesteps)]
        for item in (
            "run.stop_when_converged=false",
            f"benchmark.evaluations={self.evaluations}",
            *self.all_sets(),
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


def parse_factors(items: list[str] | tuple[str, ...]) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """``["recall.rule=A,B", "recall.capacity=0,25"]`` -> ((key, values), ...): keys among
    FACTOR_KEYS, each once; values non-empty, none twice; rules known to some agent;
    capacities integers >= 0. A one-line UserError otherwise."""
    out: list[tuple[str, tuple[str, ...]]] = []
    known_rules = sorted({r for rules in RECALL_RULES.values() for r in rules})
    for item in items:
        key, eq, text = str(item).partition("=")
        key = key.strip()
        if not eq or key not in FACTOR_KEYS:
            raise UserError(
                f"--factor {item!r}: expected KEY=V1,V2,... with KEY one of "
                f"{', '.join(FACTOR_KEYS)}"
            )
        if any(key == k for k, _ in out):
            raise UserError(f"--factor {key} given twice")
        values = tuple(v.strip() for v in text.split(","))
        if not text.strip() or any(not v for v in values):
            raise UserError(f"--factor {item!r}: expected a comma-separated list of values")
        twice = sorted({v for v in values if values.count(v) > 1})
        if twice:
            raise UserError(f"--factor {key}: {', '.join(twice)} given twice")
        for v in values:
            if key == "recall.rule" and v not in known_rules:
                raise UserError(
                    f"--factor recall.rule: unknown rule {v!r}; expected some of "
                    f"{', '.join(known_rules)}"
                )
            if key == "recall.capacity" and not (v.isdigit() and int(v) <= 100_000):
                raise UserError(f"--factor recall.capacity: {v!r} is not an integer in [0, 100000]")
        if key == "recall.capacity":
            values = tuple(str(int(v)) for v in values)
        out.append((key, values))
    return tuple(out)


@dataclass(frozen=True)
class Arm:
    """One cell of a factorial comparison: ``name`` (e.g. ``intrinsic-goals[nearest-match]``,
    the agent's own recall settings: just the agent), ``agent``, and ``sets`` the
    ``recall.KEY=VALUE`` settings it evaluates with (every factor's value for this agent)."""

    name: str
    agent: str
    sets: tuple[str, ...]


def plan_arms(
    agents: tuple[str, ...], factors: tuple[tuple[str, tuple[str, ...]], ...]
) -> tuple[list[Arm], list[str]]:
    """The arms of agents x factors, and one line per arm or factor not made.

    For each agent, a factor none of whose values applies to it (a rule it does not have, a
    capacity for an agent without a touch memory) is left out, the agent keeping its own
    setting; otherwise its values that do not apply are left out. The agent's arms are the
    product of the remaining values; an arm is named by the values that differ from the
    agent's own (its first rule, capacity 0)."""
    arms: list[Arm] = []
    notes: list[str] = []
    for agent in agents:
        kept: list[tuple[str, tuple[str, ...]]] = []
        for key, values in factors:
            field = key.split(".", 1)[1]
            typed = [int(v) if field == "capacity" else v for v in values]
            why = {
                v: recall_setting_applies(agent, field, t)
                for v, t in zip(values, typed, strict=True)
            }
            ok = tuple(v for v in values if why[v] is None)
            if not ok:
                notes.append(f"{key}: no value applies to {agent}; it keeps its own")
                continue
            for v in values:
                if why[v] is not None:
                    notes.append(f"arm {agent}[{key}={v}] not made: {why[v]}")
            kept.append((key, ok))
        own = {"recall.rule": RECALL_RULES[agent][0], "recall.capacity": "0"}
        combos: list[tuple[tuple[str, str], ...]] = [()]
        for key, values in kept:
            combos = [(*c, (key, v)) for c in combos for v in values]
        for combo in combos:
            label = [
                v if key == "recall.rule" else f"capacity={v}" for key, v in combo if v != own[key]
            ]
            name = f"{agent}[{','.join(label)}]" if label else agent
            arms.append(Arm(name, agent, tuple(f"{k}={v}" for k, v in combo)))
    return arms, notes


def base_config(opts: CompareOptions) -> Config:
    """The config every run starts from (before its agent.name and seed)."""
    parsed = parse_set(list(opts.sets))
    for section, keys in parsed.items():
        for key in keys:
            if f"{section}.{key}" in RESERVED:
                raise UserError(
                    f"--set {section}.{key}: set by {RESERVED[f'{section}.{key}']}, not --set"
                )
            if opts.tuned and f"{section}.{key}" == "benchmark.set":
                raise UserError("--set benchmark.set: a --tuned comparison runs the test set")
    if opts.timesteps < 1:
        raise UserError(f"--timesteps must be >= 1, got {opts.timesteps}")
    sets = [
        f"body.mode={opts.mode}",
        f"run.timesteps={opts.timesteps}",
        "run.trials=0",
        "run.stop_when_converged=false",
        f"benchmark.evaluations={opts.evaluations}",
        *opts.all_sets(),
    ]
    cfg = load_config(sets=sets)
    nominal_points(cfg.run.timesteps, cfg.benchmark.evaluations, schedule=cfg.benchmark.schedule)
    return cfg


def plan_compare(out: Path, opts: CompareOptions) -> Sweep:
    """The comparison's sweep: grid ``agent.name = agents``, paired seeds (the factors'
    arms are evaluations of these runs, not runs of their own)."""
    parse_agents(",".join(opts.agents))  # unknown, repeated or unavailable: refused here
    parse_factors([f"{k}={','.join(v)}" for k, v in opts.factors])
    base = base_config(opts)
    sweep = plan_sweep(
        Path(out),
        base,
        seeds=opts.seeds,
        base_seed=opts.base_seed,
        grid=[("agent.name", list(opts.agents))],
        run_options=opts.run_options(),
    )
    if opts.tuned:
        from mjgoals.compare.tune import tuned_sweep

        sweep = tuned_sweep(sweep, opts)
    return sweep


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
    from mjgoals.compare.tune import benchmark_record, spec_point_settings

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
        # the target set the runs evaluated: "test" numbers only from a test-set comparison
        "benchmark": benchmark_record(base),
        # per agent, the settings its point set besides agent.name (a tuned comparison's)
        "agent_settings": spec_point_settings(spec),
        "alignment": ALIGNMENT,
        "per_agent": per_agent,
        "statistics": comparison_statistics(agents, per_agent),
        "agent_notes": {a: AGENT_NOTES[a] for a in agents if a in AGENT_NOTES},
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
    from the spec, as :func:`plan_compare` planned it, with each agent's point settings of a
    tuned comparison); empty if the spec cannot be planned (its runs are then checked by
    agent, seed, length and evaluations alone)."""
    from mjgoals.compare.tune import spec_point_settings, with_point_settings

    try:
        sweep = plan_sweep(
            sweep_dir,
            base,
            seeds=int(spec["n_seeds"]),
            base_seed=int(spec["base_seed"]),
            grid=[("agent.name", list(agents))],
        )
        sweep = with_point_settings(sweep, spec_point_settings(spec))
    except (KeyError, TypeError, ValueError, UserError):
        return {}
    return {r.name: r.cfg for r in sweep.runs}


def evaluate_arms(
    sweep_dir: Path, agents: list[str], factors, *, errors: dict[str, str] | None = None
) -> dict[str, Any]:
    """``factorial.json``'s content: every arm (:func:`plan_arms`) evaluated on every finished
    run of its agent (:func:`mjgoals.run.evaluate.evaluate_recall`, reused when already
    written). Per arm: its settings, each seed's final success (all targets, left, right; None
    for a run that did not finish), and for an arm that is not its agent's own, the paired
    differences from the agent's own arm, seed by seed; its recall class (matched recall,
    :func:`mjgoals.compare.factorial.recall_class`); and the paired tests of the arms
    (:func:`mjgoals.compare.factorial.factorial_statistics`)."""
    from mjgoals.run.evaluate import evaluate_recall

    spec = read_spec(Path(sweep_dir))
    _, refs = refs_from_spec(Path(sweep_dir), spec)
    try:
        goal_count = from_dict(spec["base_config"]).n_goals
    except (KeyError, TypeError, ConfigError) as exc:
        raise UserError(f"{sweep_dir}/sweep_spec.json: base_config is not valid ({exc})") from None
    arms, notes = plan_arms(tuple(agents), tuple(factors))
    errors = errors or {}
    out_arms: dict[str, Any] = {}
    for arm in arms:
        seeds, rows = [], []
        for ref in sorted((r for r in refs if r.agent == arm.agent), key=lambda r: r.seed_index):
            row: dict[str, Any] = {"run": ref.name, "seed": ref.seed}
            if ref.name in errors or run_status(ref.path) != "finished":
                row["error"] = errors.get(ref.name, "not finished")
            else:
                try:
                    d = evaluate_recall(ref.path, list(arm.sets))
                    row |= {k: d[k] for k in ("success_rate", "success_left", "success_right")}
                    row["recall"] = d["recall"]
                except UserError as exc:
                    row["error"] = str(exc)
            seeds.append(ref.seed)
            rows.append(row)
        out_arms[arm.name] = {
            "agent": arm.agent,
            "sets": list(arm.sets),
            "recall_class": recall_class(arm.agent, arm.sets, goal_count=goal_count),
            "runs": rows,
        }
    return factorial_record(
        out_arms, agents=list(agents), factors=factors, not_made=notes, goal_count=goal_count
    )


def write_compare(sweep_dir: Path, data: dict[str, Any]) -> dict[str, Path]:
    """Write compare.json, compare.csv, the two figures and compare.md into ``sweep_dir``;
    with a factorial, also factorial.json and its figure (factorial.png)."""
    from mjgoals.compare.figures import fig_coverage, fig_factorial, fig_success
    from mjgoals.compare.markdown import factorial_markdown, markdown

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
    text = markdown(data)
    from mjgoals.compare.tune import set_label_markdown

    title, _, rest = text.partition("\n\n")
    text = f"{title}\n\n{set_label_markdown(data)}\n\n{rest}"
    notes = data.get("agent_notes") or {}
    if notes:
        text += "\n## What the rows are\n\n"
        text += "".join(f"- `{a}`: {note}.\n" for a, note in notes.items())
    if data.get("factorial"):
        paths["factorial"] = sweep_dir / FACTORIAL_JSON
        write_json(paths["factorial"], data["factorial"])
        paths["factorial_figure"] = sweep_dir / FIG_FACTORIAL
        fig_factorial(data, paths["factorial_figure"])
        text += factorial_markdown(data["factorial"])
    atomic_write_bytes(paths["md"], text.encode())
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
    tuned = None
    if opts.tuned:
        from mjgoals.compare.tune import check_points, read_tuned

        check_points(sweep)
        tuned = read_tuned(opts.tuned).record(opts.agents)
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
    if tuned is not None:
        data["tuned"] = tuned
    if opts.factors:
        data["factorial"] = evaluate_arms(sweep.out, data["agents"], opts.factors, errors=errors)
    paths = write_compare(sweep.out, data)
    if echo:
        from mjgoals.compare.markdown import text_table

        inv = agg["invocation"]
        print(
            f"compare: {inv['runs_executed']} of {len(sweep.runs)} run(s) executed now, "
            f"the others already finished ({inv['wall_seconds']:.1f} s)"
        )
        print(text_table(data))
        from mjgoals.compare.tune import set_label

        print(f"compare: {set_label(data)}")
        for agent, note in (data.get("agent_notes") or {}).items():
            print(f"compare: {agent} is {note}")
        if data.get("factorial"):
            fact = data["factorial"]
            for note in fact["not_made"]:
                print(f"compare: {note}")
            for name, a in fact["arms"].items():
                mean = "-" if a["mean"] is None else f"{a['mean']:.3f}"
                pd = a.get("paired_difference")
                diff = "" if pd is None or pd["mean"] is None else f" ({pd['mean']:+.3f} paired)"
                print(f"compare: arm {name}: success at T {mean}{diff}")
            from mjgoals.compare.markdown import factorial_summary_lines

            for line in factorial_summary_lines(fact):
                print(f"compare: {line}")
        for agent, a in data["per_agent"].items():
            for f in a["failed"]:
                print(f"compare: {agent}: run {f['name']} not used: {f['error']}")
        print(f"compare: {paths['json']}, {paths['md']}")
    return {"sweep": agg, "compare": data}


def command_text(data: dict[str, Any]) -> str:
    """The recorded command as one shell line (or a note if none was recorded)."""
    cmd = data.get("command")
    return shlex.join(cmd) if cmd else "(not recorded)"
