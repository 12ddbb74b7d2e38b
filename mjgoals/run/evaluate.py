"""Goal recall over a whole run: every goal's skill, recalled from the rest posture."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from mjgoals.errors import UserError
from mjgoals.run.checkpoint import load_run
from mjgoals.run.lock import DirLock
from mjgoals.run.rundir import write_json, write_table
from mjgoals.task import make_env

COLUMNS = ("goal", "has_target", "competence", "repeats", "successes", "success_rate", "mean_steps")
#: the declared type of each column of evaluation.csv (docs/rundir.md, "CSV files")
TYPES = ("int", "int", "float", "int", "int", "float", "float")


def evaluate(
    path: Path,
    repeats: int = 10,
    start_noise: float = 0.02,
    mode: str | None = None,
    max_steps: int | None = None,
    seed: int = 0,
) -> dict:
    """Recall each goal ``repeats`` times; write ``path/evaluation.csv`` and ``.json``
    (``evaluation-<mode>.*`` when ``mode`` is not the run's).

    Repeat 0 starts exactly at the rest posture; later repeats add |N(0, start_noise)| rad,
    kept inside the joint limits (the rest posture sits at the lower limits). The recall's
    reset window brings the body to that start posture (``mjgoals.agent.recall``).
    Returns {"rows": [...], "summary": {}}.
    """
    if repeats < 1:
        raise UserError("--repeats must be >= 1")
    if not math.isfinite(start_noise) or start_noise < 0:
        raise UserError(f"--start-noise must be a finite number >= 0, got {start_noise}")
    if max_steps is not None and max_steps < 1:
        raise UserError("--max-steps must be >= 1")
    loaded = load_run(path)  # validates the run directory and its checkpoint
    path, cfg, agent = Path(path), loaded.cfg, loaded.agent
    if cfg.run.random:
        raise UserError(f"{path} is a random-behaviour run: it has no learnt goals")
    env = make_env(cfg, mode)
    rng = np.random.default_rng(seed)
    rows = []
    for goal in range(cfg.n_goals):
        has = bool(agent.has_target[goal])
        body = agent.body
        succ, steps = 0, []
        for r in range(repeats):
            start = body.rest.copy()
            if r > 0 and start_noise > 0:
                jitter = np.abs(rng.normal(0.0, start_noise, body.n_joints))
                start = np.clip(body.rest + jitter, body.lower, body.upper)
            res = agent.recall(goal, env, max_steps=max_steps, start_posture=start)
            succ += int(res.matched)
            if res.matched:
                steps.append(res.steps)
        rows.append(
            (
                goal,
                int(has),
                float(agent.competence[goal]),
                repeats,
                succ,
                succ / repeats,
                float(np.mean(steps)) if steps else float("nan"),
            )
        )

    # the run's own mode writes evaluation.csv; another mode gets a file of its own
    stem = "evaluation" if mode in (None, cfg.body.mode) else f"evaluation-{mode}"
    with DirLock(path):  # not while a run writes this directory
        write_table(path / f"{stem}.csv", COLUMNS, rows, types=TYPES)
    rates = np.array([r[5] for r in rows])
    summary = {
        "mode": mode or cfg.body.mode,
        "repeats": repeats,
        "start_noise": start_noise,
        "mean_success_rate": float(rates.mean()),
        "goals_recalled_90": int((rates >= 0.9).sum()),
        "mean_steps": float(np.nanmean([r[6] for r in rows])) if any(r[4] for r in rows) else None,
    }
    with DirLock(path):
        write_json(
            path / f"{stem}.json",
            {"summary": summary, "rows": [dict(zip(COLUMNS, r, strict=True)) for r in rows]},
        )
    return {"rows": rows, "summary": summary}


#: columns of evaluation-benchmark_<set>.csv (``mjgoals evaluate DIR --set SET``): one row per
#: start of the v2 benchmark (docs/benchmark.md, "Version 2"), then one row "pooled"
BENCHMARK_COLUMNS = (
    "start",  # "rest", "start_0".., or "pooled" (every start)
    "success",  # per-hand success over the set's targets (cells weighted equally), 0-1
    "blind",  # hand-blind success (the whole touch matches), 0-1
    "reached_any",  # the per-hand criterion held after some command, 0-1
    "ceiling",  # share of targets the body reproduces from this start in this mode, 0-1
    "success_left",  # per-hand success over the targets that name each hand
    "success_right",
    "success_one_hand",  # per-hand success over the one-hand / two-hand targets
    "success_two_hand",
    "n_targets",
)
BENCHMARK_TYPES = ("str", *("float",) * 8, "int")


def benchmark_rows(res) -> list[tuple]:
    """The rows of ``BENCHMARK_COLUMNS`` of a :class:`mjgoals.benchmark.BenchmarkResultV2`."""
    two = res.hands.sum(axis=1) == 2

    def row(name, sel):
        s, b, r, c = res.success[sel], res.blind[sel], res.steps[sel] > 0, res.ceiling[sel]
        by = [
            float(s[:, res.hands[:, k]].mean()) if res.hands[:, k].any() else float("nan")
            for k in range(min(2, res.hands.shape[1]))
        ]
        kinds = [float(s[:, m].mean()) if m.any() else float("nan") for m in (~two, two)]
        return (
            name,
            float(s.mean()),
            float(b.mean()),
            float(r.mean()),
            float(c.mean()),
            *by,
            *kinds,
            res.n_targets,
        )

    rows = [row(name, slice(k, k + 1)) for k, name in enumerate(res.origins)]
    rows.append(row("pooled", slice(None)))
    return rows


def evaluate_benchmark(
    path: Path, *, set_name: str, mode: str | None = None, starts: str = "all"
) -> dict:
    """The self-touch benchmark v2 (set ``set_name``, "dev" | "test") on a finished run's
    agent, the recall of the runs' evaluations: write ``path/evaluation-benchmark_<set>.csv``
    (``BENCHMARK_COLUMNS``) and ``.json`` (``..._<set>_<mode>.*`` when ``mode`` is not the
    run's). Returns the result's ``to_dict()``."""
    from mjgoals.agents.intrinsic_goals import paper_agent
    from mjgoals.benchmark.evaluate_v2 import evaluate_v2
    from mjgoals.benchmark.targets_v2 import SETS, load_targets_v2

    if set_name not in SETS:
        raise UserError(f"--set must be one of {', '.join(SETS)}, got {set_name!r}")
    loaded = load_run(path)
    path, cfg, agent = Path(path), loaded.cfg, loaded.agent
    run_mode = cfg.body.mode
    if mode not in (None, run_mode):
        cfg = dataclasses.replace(cfg, body=dataclasses.replace(cfg.body, mode=mode))
    k = cfg.benchmark.max_steps
    wrapped = paper_agent(cfg, agent, np.random.SeedSequence(cfg.run.seed))
    res = evaluate_v2(
        lambda target: wrapped.recall(target, max_steps=k),
        env=make_env(cfg),
        targets=load_targets_v2(set_name),
        max_steps=k,
        rule=cfg.benchmark.rule,
        starts=starts,
    )
    stem = f"evaluation-benchmark_{set_name}"
    if mode not in (None, run_mode):
        stem += f"_{mode}"
    out = res.to_dict()
    with DirLock(path):
        write_table(
            path / f"{stem}.csv", BENCHMARK_COLUMNS, benchmark_rows(res), types=BENCHMARK_TYPES
        )
        write_json(path / f"{stem}.json", out)
    return out
