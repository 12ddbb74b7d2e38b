"""The upper body's battery: N seeds x modes x agents, each a run directory, then a summary.

Run: ``python scripts/upper_body_battery.py --out DIR [--seeds 10] [--modes kinematic,physics]
[--agents intrinsic-goals,random,babbling,knowledge,goal-babbling] [--timesteps 100000]``.

Every run is a run directory ``DIR/runs/<mode>/<agent>/seed<NN>`` made by the one runner
(``mjgoals.run.runner.run``) with ``body.name = "upper-body"``; a finished run is skipped and an
interrupted one resumed, so the battery can be stopped and started again (Ctrl-C is safe: the
run checkpoints). A progress line is printed per run. Then ``DIR/battery.json`` and
``DIR/battery.md`` summarise (docs/bodies.md, "Measured"):

* the paper's agents (intrinsic-goals, uniform-goals): goals discovered and competent over
  time (the run's snapshots and its end), whether and when the map converged (all goals
  competent), and which body parts are learnt first: each goal's body part is the part
  holding most of its matched touch (the touching hand's own skin left out unless a hand is
  what was touched), and it is learnt at its first match with competence
  psi >= 0.9 (``mjgoals.agent.predictor.COMPETENT``); per part, the median such timestep over
  goals and seeds;
* every agent: per-hand body-part coverage, BabyBench's measure: the fraction of the body
  parts a hand can touch (all but its own hand and forearm) of which it touched at least one
  taxel during learning (``coverage.npz``, docs/benchmark.md);
* speed: timesteps/s of each run (``summary.json``), and, in physics mode, the bare
  ``mj_step`` floor on this body (``substeps`` MuJoCo steps of the skinless model under a
  random servo target, no agent, no touch) in env steps per second.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import mjgoals.body  # noqa: F401  (selects the GL backend first)
from mjgoals.agent.predictor import COMPETENT
from mjgoals.agents import AGENTS, PAPER_AGENTS
from mjgoals.body import get_body
from mjgoals.config import load_config
from mjgoals.run.rundir import RunDir
from mjgoals.run.runner import run

DEFAULT_AGENTS = ("intrinsic-goals", "random", "babbling", "knowledge", "goal-babbling")
MODES = ("kinematic", "physics")


def run_dir(out: Path, mode: str, agent: str, seed: int) -> Path:
    return out / "runs" / mode / agent / f"seed{seed:02d}"


def _finished(path: Path) -> bool:
    try:
        return bool(json.loads((path / "summary.json").read_text()).get("finished"))
    except (OSError, ValueError):
        return False


def run_one(path: Path, mode: str, agent: str, seed: int, timesteps: int, sets: list[str]) -> str:
    """Run (or resume, or skip) one run directory; returns what was done."""
    if _finished(path):
        return "skipped (finished)"
    if (path / "checkpoint.json").exists():
        run(None, path, resume=True, progress=False)
        return "resumed"
    cfg_sets = [
        "body.name=upper-body",
        f"body.mode={mode}",
        f"agent.name={agent}",
        f"run.seed={seed}",
        f"run.timesteps={timesteps}",
        "run.trials=0",
        *sets,
    ]
    if agent == "random":
        cfg_sets = [s for s in cfg_sets if not s.startswith("agent.name=")] + ["run.random=true"]
    path.parent.mkdir(parents=True, exist_ok=True)
    run(load_config(sets=cfg_sets), path, progress=False)
    return "ran"


# ------------------------------------------------------------------------------- measures
def part_coverage(counts: np.ndarray, body) -> dict[str, float]:
    """Per hand, the fraction of reachable body parts (all but its own hand and forearm) it
    touched at least once; ``counts`` (2, n) coverage counts [left, right]."""
    parts = np.asarray(body.sensor_parts)
    names = list(body.body_parts)
    out = {}
    for h, side in enumerate(("left", "right")):
        own = {f"{side}_hand", f"{side}_forearm"}
        reach = [k for k, p in enumerate(names) if p not in own]
        touched = [k for k in reach if counts[h, parts == k].any()]
        out[side] = len(touched) / len(reach)
    return out


def paper_measures(rd: RunDir, body) -> dict:
    """Goals over time, convergence and the body part of each learnt goal of a paper run."""
    summ = rd.summary()
    snap = rd.snapshots()
    over_time = [
        {
            "timestep": int(t),
            "discovered": int(d.sum()),
            "competent": int((p >= COMPETENT).sum()),
        }
        for t, d, p in zip(snap["timestep"], snap["discovered"], snap["psi"], strict=True)
    ]
    over_time.append(
        {
            "timestep": int(summ["timesteps"]),
            "discovered": int(summ["goals_discovered"]),
            "competent": int(summ["goals_competent"]),
        }
    )
    m = rd.matches()
    parts = np.asarray(body.sensor_parts)
    names = list(body.body_parts)
    learnt = {}  # goal -> (timestep learnt, body part)
    for g in np.unique(m["goal"]):
        rows = np.flatnonzero(m["goal"] == g)
        touch = m["touch"][rows].sum(axis=0)
        per_part = np.bincount(parts, weights=touch, minlength=len(names))
        # the touched part, not the toucher: a hand's own skin counts only in hand-to-hand
        # touch (a touching hand feels the contact too)
        hands = [names.index(h) for h in body.hands]
        others = per_part.copy()
        others[hands] = 0.0
        per_part = others if others.max() > 0 else per_part
        part = names[int(per_part.argmax())] if per_part.max() > 0 else None
        comp = rows[m["psi"][rows, g] >= COMPETENT]
        if part is not None and len(comp):
            learnt[int(g)] = (int(m["timestep"][comp[0]]), part)
    return {
        "over_time": over_time,
        "converged": bool(summ["converged"]),
        "converged_timestep": summ["converged_timestep"],
        "learnt": learnt,
    }


def mj_step_floor(substeps: int, *, seconds: float = 2.0) -> float:
    """Env steps per second of bare ``mj_step(model, data, substeps)`` on the upper body's
    skinless model, ctrl re-drawn every step within the joint ranges (no agent, no touch)."""
    import mujoco

    from mjgoals.body.upper_body import model as ub_model

    m = ub_model.build_model(skin=False)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    lo, hi = m.actuator_ctrlrange.T
    d.qpos[:] = ub_model.rest_posture()
    mujoco.mj_forward(m, d)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        d.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(m, d, substeps)
        steps += 1
    return steps / (time.perf_counter() - t0)


def _median(xs):
    return float(np.median(xs)) if len(xs) else None


def summarise(out: Path, modes, agents, seeds, body) -> dict:
    result: dict = {"body": body.name, "modes": {}}
    for mode in modes:
        per_agent = {}
        for agent in agents:
            runs = [run_dir(out, mode, agent, s) for s in seeds]
            runs = [p for p in runs if _finished(p)]
            cov, speed, paper = [], [], []
            for p in runs:
                rd = RunDir(p)
                counts = np.load(p / "coverage.npz")["counts"]
                cov.append(part_coverage(counts, body))
                speed.append(float(rd.summary()["timesteps_per_second"]))
                if agent in PAPER_AGENTS and agent != "random":
                    paper.append(paper_measures(rd, body))
            entry = {
                "runs": len(runs),
                "coverage_left": _median([c["left"] for c in cov]),
                "coverage_right": _median([c["right"] for c in cov]),
                "timesteps_per_second": _median(speed),
            }
            if paper:
                entry["discovered_end"] = _median([r["over_time"][-1]["discovered"] for r in paper])
                entry["competent_end"] = _median([r["over_time"][-1]["competent"] for r in paper])
                entry["converged"] = sum(r["converged"] for r in paper)
                entry["converged_timestep"] = _median(
                    [r["converged_timestep"] for r in paper if r["converged_timestep"] is not None]
                )
                by_part: dict[str, list[int]] = {}
                for r in paper:
                    for t, part in r["learnt"].values():
                        by_part.setdefault(part, []).append(t)
                entry["parts_learnt"] = sorted(
                    (
                        {"part": k, "goals": len(v), "median_timestep": _median(v)}
                        for k, v in by_part.items()
                    ),
                    key=lambda e: e["median_timestep"],
                )
                entry["over_time"] = [r["over_time"] for r in paper]
            per_agent[agent] = entry
        result["modes"][mode] = {"agents": per_agent}
        if mode == "physics":
            result["modes"][mode]["mj_step_floor_steps_per_second"] = mj_step_floor(body.substeps)
    return result


def markdown(res: dict) -> str:
    lines = [f"# Battery on the {res['body']} body", ""]
    for mode, m in res["modes"].items():
        lines += [f"## {mode}", ""]
        if "mj_step_floor_steps_per_second" in m:
            lines += [
                f"bare `mj_step` floor: {m['mj_step_floor_steps_per_second']:.0f} env steps/s",
                "",
            ]
        lines += [
            "| agent | runs | discovered | competent | converged | t_conv (median) "
            "| coverage L | coverage R | timesteps/s |",
            "|---|---|---|---|---|---|---|---|---|",
        ]

        def f(v, fmt="{:.2f}"):
            return "-" if v is None else fmt.format(v)

        for agent, e in m["agents"].items():
            lines.append(
                f"| {agent} | {e['runs']} | {f(e.get('discovered_end'), '{:.0f}')} "
                f"| {f(e.get('competent_end'), '{:.0f}')} | {e.get('converged', '-')} "
                f"| {f(e.get('converged_timestep'), '{:.0f}')} | {f(e['coverage_left'])} "
                f"| {f(e['coverage_right'])} | {f(e['timesteps_per_second'], '{:.0f}')} |"
            )
        lines.append("")
        for agent, e in m["agents"].items():
            if e.get("parts_learnt"):
                order = ", ".join(
                    f"{p['part']} ({p['goals']}, t~{p['median_timestep']:.0f})"
                    for p in e["parts_learnt"]
                )
                lines += [f"{agent}, body parts in the order learnt: {order}", ""]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--base-seed", type=int, default=0)
    ap.add_argument("--modes", default=",".join(MODES))
    ap.add_argument("--agents", default=",".join(DEFAULT_AGENTS))
    ap.add_argument("--timesteps", type=int, default=100_000)
    ap.add_argument("--set", action="append", default=[], dest="sets", metavar="SECTION.KEY=V")
    args = ap.parse_args(argv)
    modes = [m for m in args.modes.split(",") if m]
    agents = [a for a in args.agents.split(",") if a]
    for m in modes:
        if m not in MODES:
            ap.error(f"unknown mode {m!r}; expected {', '.join(MODES)}")
    for a in agents:
        if a not in AGENTS:
            ap.error(f"unknown agent {a!r}; expected one of {', '.join(AGENTS)}")
    seeds = list(range(args.base_seed, args.base_seed + args.seeds))
    jobs = [(m, a, s) for m in modes for a in agents for s in seeds]
    t0 = time.perf_counter()
    for k, (mode, agent, seed) in enumerate(jobs, 1):
        path = run_dir(args.out, mode, agent, seed)
        t = time.perf_counter()
        try:
            what = run_one(path, mode, agent, seed, args.timesteps, args.sets)
        except Exception as exc:  # noqa: BLE001 - one run's failure is reported, not fatal
            what = f"FAILED: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        tps = ""
        if _finished(path):
            tps = f", {RunDir(path).summary()['timesteps_per_second']:.0f} ts/s"
        print(
            f"[{k}/{len(jobs)}] {mode} {agent} seed {seed}: {what} "
            f"({time.perf_counter() - t:.1f} s{tps}; {time.perf_counter() - t0:.0f} s total)",
            flush=True,
        )
    res = summarise(args.out, modes, agents, seeds, get_body("upper-body"))
    (args.out / "battery.json").write_text(json.dumps(res, indent=1) + "\n")
    (args.out / "battery.md").write_text(markdown(res))
    print(f"battery: {args.out / 'battery.json'}, {args.out / 'battery.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
