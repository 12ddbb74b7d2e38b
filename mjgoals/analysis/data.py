"""What the figures compute, as plain numbers, from a run directory's logs and snapshots alone.

Every function here is pure numpy on the arrays that :class:`mjgoals.run.rundir.RunDir` returns,
so the figures (``figures.py``) only draw, and the tests can recompute each quantity on their
own. The definitions follow the paper's figures and the authors' analysis scripts.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjgoals.config import Config
from mjgoals.errors import UserError
from mjgoals.run.lock import lock_holder
from mjgoals.run.rundir import MATCHES, SNAPSHOTS, SUMMARY, TRIALS, RunDir

#: how long :func:`load_run` reads a run being written again for a consistent set (s)
SNAPSHOT_WAIT = 5.0
SNAPSHOT_POLL = 0.1  # s between two reads

PSI_DECIMALS = 4  # the authors' code logs psi with {:6.4f}; the plateau is found at that precision


@dataclass
class RunData:
    """Everything a figure may use, read once."""

    path: Path
    cfg: Config
    trials: dict[str, np.ndarray]
    matches: dict[str, np.ndarray]
    snapshots: dict[str, np.ndarray]
    summary: dict | None

    @property
    def n_goals(self) -> int:
        return self.cfg.n_goals

    @property
    def grid_side(self) -> int:
        return self.cfg.goal_generator.grid_side

    @property
    def layout(self) -> str:
        return self.cfg.body.sensor_layout

    @property
    def last_timestep(self) -> int:
        end = self.trials["end_timestep"]
        return int(end[-1]) if end.size else 0


def load_run(path: Path, *, wait_seconds: float = SNAPSHOT_WAIT) -> RunData:
    """Read a run directory; any missing or corrupt part raises a one-line ``UserError``, and
    so does a derived file inconsistent with ``summary.json`` (row counts, last timestep).

    A run being written (its writer holds ``DIR/.lock``, mjgoals.run.lock) replaces its
    derived files one after the other at each checkpoint, so a read can catch some new and
    some old. The derived files are then read again, until they agree and none changed during
    the read, for at most ``wait_seconds``; then a one-line UserError says the run is in use
    (not that it needs repair). Without a writer an inconsistent set is damaged, as before.
    """
    rd = RunDir(Path(path))
    cfg = rd.config()
    deadline = time.monotonic() + wait_seconds
    while True:
        before = _stamps(rd.path)
        trials = rd.trials()
        matches = rd.matches()
        snapshots = rd.snapshots()
        summary = rd.summary() if rd.has(SUMMARY) else None
        problem: UserError | None = None
        if summary is not None:
            try:
                rd.check_consistent(summary, trials, matches, snapshots)
            except UserError as exc:
                problem = exc
        if problem is None and _stamps(rd.path) == before:
            return RunData(rd.path, cfg, trials, matches, snapshots, summary)
        holder = lock_holder(rd.path)
        if holder is None and problem is not None:
            raise problem  # nobody is writing: the files are damaged
        if time.monotonic() >= deadline:
            who = f"PID {holder}" if holder and holder > 0 else "another process"
            raise UserError(
                f"{rd.path} is in use by {who} (a run is writing it): its files changed "
                f"while being read for {wait_seconds:g} s; try again, or when the run ends"
            )
        time.sleep(SNAPSHOT_POLL)


def _stamps(path: Path) -> list[tuple[int, int, int] | None]:
    """(inode, mtime ns, size) of each derived file the figures read (None: absent): an
    atomic replacement changes the inode."""
    out: list[tuple[int, int, int] | None] = []
    for name in (TRIALS, MATCHES, SNAPSHOTS, SUMMARY):
        try:
            st = os.stat(path / name)
        except OSError:
            out.append(None)
            continue
        out.append((st.st_ino, st.st_mtime_ns, st.st_size))
    return out


def sensor_positions(layout: str, n: int = 30) -> np.ndarray:
    """Normalised sensor positions along the body line (0 = left hand tip, 1 = right hand tip)."""
    from mjgoals.body.model import BODY_LENGTH, sensor_arclengths

    return np.asarray(sensor_arclengths(layout, n), dtype=np.float64) / BODY_LENGTH


def map_cell(k: int, side: int) -> tuple[int, int]:
    """(row from the top, column) of goal unit k on a side x side map drawing (Figs 4, video
    mosaic): column = k % side, map row k // side counted from the bottom."""
    return side - 1 - k // side, k % side


# ----------------------------------------------------------------------------- plateau
def plateau_index(psi: np.ndarray, decimals: int = PSI_DECIMALS) -> int | None:
    """First index from which ``psi`` (rounded) stays at its global maximum; None if empty.

    If the last value is below the maximum (the goal lost competence and has not regained it),
    there is no plateau and the result is ``len(psi)``.
    """
    v = np.round(np.asarray(psi, dtype=np.float64), decimals)
    if v.size == 0:
        return None
    below = np.flatnonzero(v < v.max())
    return 0 if below.size == 0 else int(below[-1]) + 1


def plateau(matches: dict[str, np.ndarray], n_goals: int, last_timestep: int) -> dict:
    """Per-goal plateau start (timestep) over the match rows, and T_learnt = the latest of them.

    ``last_match_psi`` is every goal's psi in the last match row, i.e. before that trial's
    update (as logged), not the run's final psi (that is in the snapshots). A goal without a
    plateau (it ended below its maximum) counts with the last match timestep. With no match at
    all, T_learnt is the run's last timestep.
    """
    ts = matches["timestep"]
    psi = matches["psi"]
    starts, reached = [], []
    for k in range(n_goals):
        i = plateau_index(psi[:, k]) if ts.size else None
        reached.append(i is not None and i < ts.size)
        starts.append(None if i is None else int(ts[min(i, ts.size - 1)]))
    known = [s for s in starts if s is not None]
    t_learnt = max(known) if known else int(last_timestep)
    last = psi[-1].tolist() if ts.size else [0.0] * n_goals
    return {
        "plateau_timestep": starts,
        "plateau_reached": reached,
        "t_learnt": int(t_learnt),
        "last_match_psi": last,
    }


# ----------------------------------------------------------------------------- sensors
def per_goal_sensor_means(touch: np.ndarray, goal: np.ndarray, n_goals: int):
    """Mean touch of each sensor per goal over the given match rows with any touch > 0.

    Returns (means (N, 30) with nan rows for goals without rows, counts (N,) int).
    """
    keep = touch.sum(axis=1) > 0
    touch, goal = touch[keep], goal[keep]
    n_sensors = touch.shape[1] if touch.ndim == 2 else 30
    means = np.full((n_goals, n_sensors), np.nan)
    counts = np.zeros(n_goals, dtype=np.int64)
    for k in range(n_goals):
        rows = touch[goal == k]
        counts[k] = len(rows)
        if len(rows):
            means[k] = rows.mean(axis=0)
    return means, counts


def over_goals(means: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Mean and sd (ddof=1, 0 if a single goal) over the goals that have data."""
    have = ~np.isnan(means).any(axis=1)
    m = means[have]
    if len(m) == 0:
        nan = np.full(means.shape[1], np.nan)
        return nan, nan, 0
    sd = m.std(axis=0, ddof=1) if len(m) > 1 else np.zeros(means.shape[1])
    return m.mean(axis=0), sd, int(len(m))


def three_quarter_index(mean: np.ndarray, repeat: int = 30) -> float:
    """Fig 3A order, the R scripts' ``mid.prop.idx``: each sensor's activation repeated
    ``repeat`` times, the (1-based) index at which the cumulative sum reaches 3/4 of the total,
    divided by ``repeat``. Goals without data sort last (inf)."""
    if np.isnan(mean).any() or mean.sum() <= 0:
        return np.inf
    c = np.cumsum(np.repeat(np.asarray(mean, dtype=np.float64), repeat))
    return float(np.argmax(c >= 0.75 * c[-1]) + 1) / repeat


def sensors_window(t_learnt: int) -> tuple[int, int]:
    """Fig 3A/3B window: [T_learnt - 150,000, T_learnt + 3,000]."""
    return t_learnt - 150_000, t_learnt + 3_000


def sensors_at_matches(run: RunData, lo: int, hi: int):
    """Per-goal sensor means at matches with lo <= timestep <= hi."""
    ts = run.matches["timestep"]
    sel = (ts >= lo) & (ts <= hi)
    return per_goal_sensor_means(run.matches["touch"][sel], run.matches["goal"][sel], run.n_goals)


def random_profile(rt: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Random-behaviour reference: mean activation over touched steps and touch frequency."""
    touched = max(int(rt["touched_steps"]), 1)
    steps = max(int(rt["steps"]), 1)
    return {
        "mean_when_touched": np.asarray(rt["touch_sum_when_touched"], float) / touched,
        "frequency": np.asarray(rt["touched_count"], float) / steps,
    }


# ----------------------------------------------------------------------------- competence
def competence_bins(run: RunData, t_hi: int, width: int = 1000) -> dict[str, np.ndarray]:
    """Fig 6: psi of all goals over match rows with timestep <= t_hi, in bins of ``width``.

    Bin b holds timesteps [b*width, (b+1)*width). Statistics are over rows x goals.
    """
    ts = run.matches["timestep"]
    sel = ts <= t_hi
    ts, psi = ts[sel], run.matches["psi"][sel]
    b = ts // width
    out = {k: [] for k in ("bin_start", "bin_end", "rows", "mean", "sd", "min", "max")}
    for v in np.unique(b):
        x = psi[b == v].ravel()
        out["bin_start"].append(int(v * width))
        out["bin_end"].append(int((v + 1) * width))
        out["rows"].append(int((b == v).sum()))
        out["mean"].append(float(x.mean()))
        out["sd"].append(float(x.std(ddof=1)) if x.size > 1 else 0.0)
        out["min"].append(float(x.min()))
        out["max"].append(float(x.max()))
    return {k: np.asarray(v) for k, v in out.items()}


def formation_rows(run: RunData, t_max_limit: int, per_half: int = 5) -> list[int]:
    """Fig 7: match-row indices of the psi snapshots (5 in [0, Tmax/2], 5 in [0.6 Tmax, Tmax])."""
    ts = run.matches["timestep"]
    ok = np.flatnonzero(ts <= t_max_limit)
    if ok.size == 0:
        return []
    t_max = ts[ok[-1]]
    rows = []
    for lo, hi in ((0.0, 0.5), (0.6, 1.0)):
        idx = ok[(ts[ok] >= lo * t_max) & (ts[ok] <= hi * t_max)]
        if idx.size:
            pick = np.unique(np.round(np.linspace(0, idx.size - 1, per_half)).astype(int))
            rows.extend(int(i) for i in idx[pick])
    return rows


# ----------------------------------------------------------------------------- durations
def successful_trials(run: RunData, t_hi: int) -> dict[str, np.ndarray]:
    """Figs 8/9: matched trials with end <= t_hi: goal, duration, psi before, per-goal age.

    duration = the trials.csv duration column, which equals the difference of consecutive
    trial-end timesteps (includes the rest window); psi is the matched goal's competence before
    the trial's update (from matches.npz, which has one row per matched trial).
    """
    end = run.trials["end_timestep"]
    goal = run.trials["goal"]
    idx = np.flatnonzero((run.trials["matched"] == 1) & (goal >= 0) & (end <= t_hi))
    g = goal[idx]
    rows = np.searchsorted(run.matches["trial"], run.trials["trial"][idx])
    psi = run.matches["psi"][rows, g].astype(np.float64) if idx.size else np.zeros(0)
    age = np.zeros(idx.size, dtype=np.int64)
    seen: dict[int, int] = {}
    for j, k in enumerate(g):
        age[j] = seen.get(int(k), 0)
        seen[int(k)] = age[j] + 1
    return {
        "trial": run.trials["trial"][idx],
        "end_timestep": end[idx],
        "goal": g,
        "duration": run.trials["duration"][idx].astype(np.float64),
        "psi": psi,
        "age": age,
    }


def duration_by_age(succ: dict[str, np.ndarray], smooth: int = 10) -> dict[str, np.ndarray]:
    """Per age (0-based success count of the goal): n, mean and sd of duration, mean psi."""
    ages = np.unique(succ["age"])
    n, mean, sd, mpsi = [], [], [], []
    for a in ages:
        d = succ["duration"][succ["age"] == a]
        n.append(d.size)
        mean.append(d.mean())
        sd.append(d.std(ddof=1) if d.size > 1 else 0.0)
        mpsi.append(succ["psi"][succ["age"] == a].mean())
    mean = np.asarray(mean, dtype=np.float64)
    return {
        "age": ages,
        "n_goals": np.asarray(n),
        "mean_duration": mean,
        "sd_duration": np.asarray(sd, dtype=np.float64),
        "smoothed_mean_duration": moving_average(mean, smooth),
        "mean_psi": np.asarray(mpsi, dtype=np.float64),
    }


def moving_average(x: np.ndarray, k: int) -> np.ndarray:
    """Centred ``k``-point moving average, as R's ``stats::filter(x, rep(1/k, k))`` (sides = 2):
    point i averages x[i - (k-1)//2 .. i + k//2] (for even k one more point ahead than behind,
    as R does); points without a full window are nan (R's NA)."""
    x = np.asarray(x, dtype=np.float64)
    out = np.full(x.size, np.nan)
    if k < 1 or x.size < k:
        return out
    c = np.concatenate([[0.0], np.cumsum(x)])
    back = (k - 1) // 2
    i = np.arange(back, x.size - k // 2)
    out[i] = (c[i + k // 2 + 1] - c[i - back]) / k
    return out


def history_windows(run: RunData, width: int = 10_000, count: int = 10):
    """Fig 10: per window w (timesteps w*width+1 .. (w+1)*width), the per-goal sensor means."""
    out = []
    for w in range(count):
        lo, hi = w * width + 1, (w + 1) * width
        means, counts = sensors_at_matches(run, lo, hi)
        out.append((lo, hi, means, counts))
    return out
