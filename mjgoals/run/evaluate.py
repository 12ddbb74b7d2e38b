"""Evaluating a finished run's agent: goal recall over a whole run (every goal's skill,
recalled from the rest posture; :func:`evaluate`), and the self-touch benchmark under other
recall settings (:func:`evaluate_recall`, docs/agents.md "Recall rules", docs/compare.md)."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from mjgoals.agents import PAPER_AGENTS, agent_class
from mjgoals.agents.intrinsic_goals import paper_agent
from mjgoals.benchmark.choose import evaluate_for, targets_for
from mjgoals.blas import one_blas_thread
from mjgoals.config import Config, ConfigError, load_config, parse_set, to_dict
from mjgoals.errors import UserError
from mjgoals.run.checkpoint import load_run
from mjgoals.run.lock import DirLock
from mjgoals.run.rundir import RunDir, read_text, run_status, write_json, write_table
from mjgoals.task import make_env

RECALL_FORMAT = "mjgoals-recall-evaluation/1"
RECALL_KEYS = ("rule", "capacity", "capacity_seed", "pace", "settle")
"""The ``recall.*`` settings :func:`evaluate_recall` may change (nothing else: the agent is
the run's)."""

COLUMNS = ("goal", "has_target", "competence", "repeats", "successes", "success_rate", "mean_steps")
#: the declared type of each column of evaluation.csv (docs/rundir.md, "CSV files")
TYPES = ("int", "int", "float", "int", "int", "float", "float")


@one_blas_thread()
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


def recall_label(recall: dict[str, Any]) -> str:
    """The file stem of a recall evaluation: ``recall-<rule>-k<capacity>`` plus any other
    setting that differs from its default (e.g. ``recall-nearest-touch-k25``)."""
    parts = [str(recall["rule"]), f"k{int(recall['capacity'])}"]
    defaults = to_dict(Config())["recall"]
    for key in RECALL_KEYS[2:]:
        if recall[key] != defaults[key]:
            parts.append(f"{key}{recall[key]}")
    return "recall-" + re.sub(r"[^A-Za-z0-9_.-]", "_", "-".join(parts))


def recall_config(cfg: Config, sets: list[str]) -> Config:
    """``cfg`` (a run's config) with ``recall.*`` overrides ``sets`` ("recall.KEY=VALUE");
    a one-line UserError for any other key or a setting that does not apply to the agent."""
    for section, keys in parse_set(list(sets)).items():
        for key in keys:
            if section != "recall" or key not in RECALL_KEYS:
                raise UserError(
                    f"--set {section}.{key}: only the recall settings "
                    f"({', '.join('recall.' + k for k in RECALL_KEYS)}) change at evaluation"
                )
    try:
        return load_config(sets=list(sets), base=cfg)
    except ConfigError as exc:
        raise UserError(str(exc)) from None


def recall_agent(path: Path, cfg: Config):
    """The agent of the finished run at ``path`` (its checkpoint: the end of learning) behind
    :class:`mjgoals.agents.base.BodyAgent`, answering under ``cfg``'s recall settings, and its
    timestep. ``cfg`` is the run's config with at most its ``recall`` section changed."""
    if cfg.agent.name in PAPER_AGENTS:
        loaded = load_run(path)
        return paper_agent(cfg, loaded.agent, np.random.SeedSequence(cfg.run.seed)), int(
            loaded.agent.timestep
        )
    from mjgoals.run.agent_job import load_agent_checkpoint

    st, _ = load_agent_checkpoint(path)
    # a fresh agent of the same kind under the new recall settings, with the learnt state
    agent = agent_class(cfg.agent.name).create(
        cfg, st.body.spec, np.random.SeedSequence(cfg.run.seed)
    )
    agent.load_state_dict(st.agent.state_dict())
    return agent, int(st.timestep)


@one_blas_thread()
def evaluate_recall(path: Path | str, sets: list[str], *, reuse: bool = True) -> dict[str, Any]:
    """The self-touch benchmark (docs/benchmark.md; the run's ``[benchmark]`` settings:
    version, set, ``max_steps``, ``rule``, starts) on the finished run at ``path``, its agent
    answering under the run's recall settings changed by ``sets`` (``recall.KEY=VALUE``; none:
    the run's own). Written to ``path/<recall_label>.json``: format, agent, timestep, the resolved
    ``recall`` section, the benchmark's summary (success_rate, per hand) and per-target
    success. With ``reuse``, an existing file of the same settings and timestep is returned
    as it is. A one-line UserError for an unfinished or unusable run or a bad setting."""
    path = Path(path)
    rd = RunDir(path)
    base = rd.config()
    if run_status(path) != "finished":
        raise UserError(f"{path} has not finished: its recall can be evaluated at the end")
    cfg = recall_config(base, sets)
    if dataclasses.replace(cfg, recall=base.recall) != base:
        raise UserError(f"{path}: only the recall settings may change at evaluation")
    recall = to_dict(cfg)["recall"]
    out = path / f"{recall_label(recall)}.json"
    timestep = int(rd.summary().get("timesteps", -1))
    if reuse and out.is_file():
        try:
            old = json.loads(read_text(out))
            if (
                old.get("format") == RECALL_FORMAT
                and old.get("recall") == recall
                and old.get("timestep") == timestep
            ):
                return old
        except (OSError, ValueError):
            pass  # unreadable: evaluated again and replaced
    agent, at = recall_agent(path, cfg)
    if at != timestep:
        raise UserError(f"{path}: checkpoint at timestep {at}, summary.json at {timestep}")
    k = cfg.benchmark.max_steps
    res = evaluate_for(
        lambda target: agent.recall(target, max_steps=k),
        section=cfg.benchmark,
        env=make_env(cfg),
        targets=targets_for(cfg.benchmark, body=cfg.body.name),
    )
    by_hand = res.by_hand()
    data = {
        "format": RECALL_FORMAT,
        "agent": cfg.agent.name,
        "seed": int(cfg.run.seed),
        "timestep": at,
        "recall": recall,
        "success_rate": res.success_rate,
        "success_left": by_hand.get("left"),
        "success_right": by_hand.get("right"),
        "n_targets": int(res.success.shape[-1]),  # v2: success is (starts, targets)
        "success": res.success.astype(int).tolist(),
    }
    with DirLock(path):  # not while a run writes this directory
        write_json(out, data)
    return data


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


@one_blas_thread()
def evaluate_benchmark(
    path: Path, *, set_name: str, mode: str | None = None, starts: str = "all"
) -> dict:
    """The self-touch benchmark v2 (set ``set_name``, "dev" | "test") on a finished run's
    agent, the recall of the runs' evaluations: write ``path/evaluation-benchmark_<set>.csv``
    (``BENCHMARK_COLUMNS``) and ``.json`` (``..._<set>_<mode>.*`` when ``mode`` is not the
    run's). Returns the result's ``to_dict()``."""
    from mjgoals.agents.intrinsic_goals import paper_agent
    from mjgoals.benchmark.choose import has_benchmark
    from mjgoals.benchmark.evaluate_v2 import evaluate_v2
    from mjgoals.benchmark.targets_v2 import SETS, load_targets_v2

    if set_name not in SETS:
        raise UserError(f"--set must be one of {', '.join(SETS)}, got {set_name!r}")
    loaded = load_run(path)
    path, cfg, agent = Path(path), loaded.cfg, loaded.agent
    if not has_benchmark(cfg.body):
        raise UserError(f"{path}: the self-touch benchmark has no target set for this body")
    run_mode = cfg.body.mode
    if mode not in (None, run_mode):
        cfg = dataclasses.replace(cfg, body=dataclasses.replace(cfg.body, mode=mode))
    k = cfg.benchmark.max_steps
    wrapped = paper_agent(cfg, agent, np.random.SeedSequence(cfg.run.seed))
    res = evaluate_v2(
        lambda target: wrapped.recall(target, max_steps=k),
        env=make_env(cfg),
        targets=load_targets_v2(set_name, body=cfg.body.name),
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
