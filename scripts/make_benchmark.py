"""Generate the self-touch benchmark's target set and write it as package data.

    python scripts/make_benchmark.py [--out mjgoals/benchmark/selftouch_v1]

Writes ``<out>.npz`` (touch, posture, hand, peak, region) and ``<out>.json`` (version, seed,
criterion, per-target hand / peak / region, counts, and the criterion's measured false-positive
rate on random postures). Deterministic: the same arguments give the same files
(``tests/test_benchmark.py`` regenerates and compares them). See docs/benchmark.md.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mjgoals.benchmark.evaluate import random_posture_match_rate
from mjgoals.benchmark.targets import DEFAULT_SEED, VERSION, generate_targets, save_targets

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "mjgoals" / "benchmark" / VERSION
FP_SEED = 1
FP_POSTURES = 20_000


def build(seed: int = DEFAULT_SEED):
    """The target set with its false-positive measurement in ``meta``."""
    ts = generate_targets(seed=seed)
    ts.meta["false_positive"] = random_posture_match_rate(ts, n_postures=FP_POSTURES, seed=FP_SEED)
    return ts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="path without extension")
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    args = ap.parse_args(argv)
    ts = build(args.seed)
    npz, js = save_targets(ts, args.out)
    print(f"{len(ts)} targets -> {npz}, {js}")
    print(json.dumps({"counts": ts.meta["counts"], "false_positive": ts.meta["false_positive"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
