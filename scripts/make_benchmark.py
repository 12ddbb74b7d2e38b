"""Generate the self-touch benchmark's target sets and write them as package data.

    python scripts/make_benchmark.py [--version 1|2] [--set dev|test|both] [--out PATH]
                                     [--body planar|upper-body]

Version 1 (``--version 1``, the default of earlier releases) writes ``<out>.npz`` (touch,
posture, hand, peak, region) and ``<out>.json`` (version, seed, criterion, per-target hand /
peak / region, counts, and the criterion's measured false-positive rate on random postures),
default ``mjgoals/benchmark/selftouch_v1``.

Version 2 (``--version 2``, the default) writes the development and test sets
``mjgoals/benchmark/selftouch_v2_dev`` and ``selftouch_v2_test`` (.npz + .json;
``mjgoals.benchmark.targets_v2``); with ``--body upper-body`` the upper body's,
``selftouch_v2_upper-body_dev`` and ``..._test`` (``mjgoals.benchmark.skin_targets``).
Deterministic: the same arguments give the same files, byte
for byte (``tests/test_benchmark.py`` and ``tests/test_benchmark_v2.py`` check it). See
docs/benchmark.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from mjgoals.benchmark.evaluate import random_posture_match_rate
from mjgoals.benchmark.skin_targets import generate_upper_body_targets_v2
from mjgoals.benchmark.targets import DEFAULT_SEED, VERSION, generate_targets, save_targets
from mjgoals.benchmark.targets_v2 import (
    BODIES_V2,
    SETS,
    file_stem,
    generate_targets_v2,
    save_targets_v2,
)

PACKAGE = Path(__file__).resolve().parents[1] / "mjgoals" / "benchmark"
DEFAULT_OUT = PACKAGE / VERSION
FP_SEED = 1
FP_POSTURES = 20_000


def build(seed: int = DEFAULT_SEED):
    """The v1 target set with its false-positive measurement in ``meta``."""
    ts = generate_targets(seed=seed)
    ts.meta["false_positive"] = random_posture_match_rate(ts, n_postures=FP_POSTURES, seed=FP_SEED)
    return ts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--version", type=int, choices=(1, 2), default=2)
    ap.add_argument("--set", choices=(*SETS, "both"), default="both", help="version 2 only")
    ap.add_argument("--out", type=Path, default=None, help="path without extension")
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED, help="version 1 only")
    ap.add_argument("--body", choices=BODIES_V2, default="planar", help="version 2 only")
    args = ap.parse_args(argv)
    if args.version == 1 and args.body != "planar":
        ap.error("version 1 is the planar body's benchmark")
    if args.version == 1:
        ts = build(args.seed)
        npz, js = save_targets(ts, args.out or DEFAULT_OUT)
        print(f"{len(ts)} targets -> {npz}, {js}")
        print(
            json.dumps({"counts": ts.meta["counts"], "false_positive": ts.meta["false_positive"]})
        )
        return 0
    names = SETS if args.set == "both" else (args.set,)
    if args.out is not None and len(names) > 1:
        ap.error("--out needs one --set")
    for name in names:
        t0 = time.perf_counter()
        if args.body == "planar":
            ts = generate_targets_v2(name)
        else:
            ts = generate_upper_body_targets_v2(name)
        npz, js = save_targets_v2(ts, args.out or PACKAGE / file_stem(name, args.body))
        print(
            f"{name}: {len(ts)} targets ({ts.meta['n_single']} one-hand, "
            f"{ts.meta['n_two_hand']} two-hand) -> {npz}, {js} "
            f"({time.perf_counter() - t0:.0f} s)"
        )
        print(json.dumps({"ceiling": ts.meta["ceiling"], "counts": ts.meta["counts"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
