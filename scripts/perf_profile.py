"""Where a learning run's time goes, function by function: a sampling profile of ``mjgoals run``.

    python scripts/perf_profile.py                        # kinematic, 300,000 timesteps
    python scripts/perf_profile.py --mode physics --timesteps 100000

Linux with ``perf`` only (Debian's ``linux-perf``); it samples the CPU clock, so it works where
hardware counters are not available. The run is the runner's own (the compiled trial loop,
seed 0, early stop and benchmark evaluations off, so that the loop is what is measured). Its
numba code is compiled afresh in this process (a temporary ``NUMBA_CACHE_DIR``, about 20 s), so
that the address of every compiled function is known; each sample is then attributed to the
compiled function it fell in (the agent's and the body's kernels, as linked into
``trials_loop``), to the C library function perf names (libm's ``tanh`` and ``exp``, MuJoCo,
BLAS), or to the Python interpreter (the runner between compiled calls). Prints each part's
share of the samples and its microseconds per timestep (share x the run's wall time / its
timesteps).
"""

from __future__ import annotations

import argparse
import bisect
import collections
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def _demangle(name: str) -> str:
    """``_ZN7mjgoals5agent...`` -> ``mjgoals.agent....`` (numba's Itanium-style names)."""
    if not name.startswith("_ZN"):
        return name
    s, i, parts = name[3:], 0, []
    while i < len(s) and s[i].isdigit():
        j = i
        while j < len(s) and s[j].isdigit():
            j += 1
        n = int(s[i:j])
        parts.append(s[j : j + n])
        i = j + n
    return ".".join(parts) or name


def _compiled_symbols(dispatcher) -> list[tuple[int, str]]:
    """(address, name) of every function defined in ``dispatcher``'s compiled libraries (the
    dispatcher's own code and every kernel linked into it), sorted by address."""
    out = {}
    for cres in dispatcher.overloads.values():
        lib = cres.library
        engine = lib._codegen._engine._ee  # the library's MCJIT engine (no public accessor)
        for fn in lib._final_module.functions:
            if fn.is_declaration:
                continue
            addr = engine.get_function_address(fn.name)
            if addr:
                out[addr] = _demangle(fn.name)
    return sorted(out.items())


def _attribute(
    samples: list[tuple[int, str]], symbols: list[tuple[int, str]]
) -> collections.Counter:
    addrs = [a for a, _ in symbols]
    counts = collections.Counter()
    for ip, sym in samples:
        if sym and sym != "[unknown]":
            counts[re.sub(r"@.*$", "", sym)] += 1
            continue
        k = bisect.bisect_right(addrs, ip) - 1
        # a function is taken to end at the next one; the last one, or a gap, at 64 KiB
        inside = k >= 0 and ip - addrs[k] < 65536
        counts[symbols[k][1] if inside else "unknown code (no symbol)"] += 1
    return counts


def _group(name: str) -> str:
    """A readable label: compiled kernels by module.function, C functions by name."""
    name = re.sub(r"^mjgoals\.", "", name)
    if name.startswith("cpython.") or name.startswith("cfunc."):
        return "numba entry wrappers"
    if name.startswith("_Py") or name.startswith("Py") or "libpython" in name:
        return "Python interpreter (runner between compiled calls)"
    return name


def _profile(mode: str, timesteps: int) -> int:
    import numpy as np  # noqa: F401  (before mjgoals: BLAS threads are set above)

    from mjgoals.config import load_config
    from mjgoals.run import fastloop
    from mjgoals.run.runner import run

    sets = [
        f"body.mode={mode}",
        "run.seed=0",
        "run.stop_when_converged=false",
        "benchmark.schedule=linear",
        "benchmark.evaluations=0",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run(load_config(sets=[*sets, "run.timesteps=500"]), f"{tmp}/warm", progress=False)
        print(f"compiled the trial loop in {time.perf_counter() - t0:.1f} s")
        symbols = _compiled_symbols(fastloop.trials_loop)
        data = f"{tmp}/perf.data"
        perf = subprocess.Popen(
            ["perf", "record", "-q", "-e", "cpu-clock", "-F", "4000", "-t", str(os.getpid())]
            + ["-o", data],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(0.5)  # perf attaches
        t0 = time.perf_counter()
        summ = run(
            load_config(sets=[*sets, f"run.timesteps={timesteps}"]), f"{tmp}/run", progress=False
        )
        wall = time.perf_counter() - t0
        perf.send_signal(2)
        perf.wait()
        script = subprocess.run(
            ["perf", "script", "-i", data, "-F", "ip,sym,dso"], capture_output=True, text=True
        )
    samples = []
    for line in script.stdout.splitlines():
        m = re.match(r"\s*([0-9a-f]+)\s+(.*?)\s*\(([^)]*)\)\s*$", line)
        if not m:
            continue
        ip, sym, dso = int(m.group(1), 16), m.group(2), os.path.basename(m.group(3))
        if sym in ("", "[unknown]") and dso and not dso.startswith(("perf-", "[unknown]")):
            sym = f"{dso} (no symbol)"  # a stripped function of a shared library
        samples.append((ip, sym))
    if not samples:
        print("perf recorded no samples (is perf allowed here? see perf_event_paranoid)")
        return 1
    counts = collections.Counter()
    for name, k in _attribute(samples, symbols).items():
        counts[_group(name)] += k
    total = sum(counts.values())
    us = wall / summ["timesteps"] * 1e6
    print(
        f"{mode}: {summ['timesteps']:,} timesteps in {wall:.2f} s ({summ['timesteps'] / wall:,.0f}"
        f"/s, {us:.2f} us per timestep; the run's setup and its two checkpoints included); "
        f"{total:,} samples"
    )
    print(f"  {'share':>6} {'us/timestep':>11}  part")
    shown = 0.0
    for name, k in counts.most_common():
        share = k / total
        if share < 0.005:
            break
        shown += share
        print(f"  {100 * share:5.1f}% {share * us:11.3f}  {name}")
    print(f"  {100 * (1 - shown):5.1f}% {(1 - shown) * us:11.3f}  the rest (parts under 0.5% each)")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mode", choices=("kinematic", "physics"), default="kinematic")
    p.add_argument("--timesteps", type=int, default=300_000)
    args = p.parse_args(argv)
    if shutil.which("perf") is None:
        print("perf_profile.py needs perf (Debian: apt-get install linux-perf)")
        return 2
    if os.environ.get("MJGOALS_PROFILE_CHILD") != "1":
        # numba must compile here (not load its disk cache) for the functions' addresses
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache, "MJGOALS_PROFILE_CHILD": "1"}
            return subprocess.call([sys.executable, __file__, *(argv or sys.argv[1:])], env=env)
    return _profile(args.mode, args.timesteps)


if __name__ == "__main__":
    sys.exit(main())
