"""How many benchmark targets a paper-agent run's goals could answer at all.

    python scripts/goal_ceiling.py RUN_DIR [RUN_DIR ...]

For each run of the paper's agent (intrinsic-goals / uniform-goals): each goal's touch is the
mean touch of its last 20 matches (``matches.npz``); the ceiling is the fraction of the shipped
targets whose cosine similarity with at least one goal's touch is >= 0.9 (the benchmark's
criterion, docs/benchmark.md). Printed beside the run's last benchmark success
(``benchmark.csv``): the gap between the two is goal choice and recall; the gap between the
ceiling and 1 is the goal map's resolution (25 goals for 100 targets). Reads the run
directories only.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from mjgoals.benchmark import COSINE_THRESHOLD, cosine_similarity, load_targets


def goal_touches(run_dir: Path, last: int = 20) -> np.ndarray:
    """(n_goals_matched, n_sensors): each matched goal's mean touch over its last matches."""
    m = np.load(run_dir / "matches.npz", allow_pickle=False)
    goal, touch = m["goal"], m["touch"]
    rows = [touch[np.flatnonzero(goal == g)[-last:]].mean(axis=0) for g in np.unique(goal)]
    return np.array(rows) if rows else np.zeros((0, touch.shape[1]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dirs", type=Path, nargs="+")
    args = ap.parse_args(argv)
    targets = load_targets().touch
    ceilings, successes = [], []
    for d in args.run_dirs:
        reps = goal_touches(d)
        ok = (cosine_similarity(targets, reps) >= COSINE_THRESHOLD).any(axis=1) if len(reps) else []
        ceiling = float(np.mean(ok)) if len(reps) else 0.0
        with (d / "benchmark.csv").open() as fh:
            success = float(list(csv.DictReader(fh))[-1]["success_rate"])
        ceilings.append(ceiling)
        successes.append(success)
        print(f"{d}: {len(reps)} goals, ceiling {ceiling:.2f}, benchmark success {success:.2f}")
    print(
        f"mean over {len(ceilings)} runs: ceiling {np.mean(ceilings):.2f}, "
        f"success {np.mean(successes):.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
