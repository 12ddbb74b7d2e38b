"""mjgoals report: the numbers are recomputed here from the raw logs, independently."""

import csv
import json
import math

import numpy as np
import pytest

from mjgoals.analysis import report
from mjgoals.cli import main

VERDICTS = {"holds", "does not hold", "not measurable"}


def _run(args):
    assert main(args) == 0


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    run, rnd = root / "run", root / "random"
    # long enough to converge in kinematic mode, stopping soon after (short hold)
    _run(
        [
            "run",
            "--mode",
            "kinematic",
            "--timesteps",
            "300000",
            "--seed",
            "1",
            "--out",
            str(run),
            "--no-progress",
            "--set",
            "run.converged_hold=5000",
        ]
    )
    _run(
        [
            "run",
            "--random",
            "--mode",
            "kinematic",
            "--timesteps",
            "20000",
            "--out",
            str(rnd),
            "--no-progress",
        ]
    )
    return run, rnd


@pytest.fixture(scope="module")
def doc(dirs):
    run, rnd = dirs
    _run(["report", str(run), "--random-run", str(rnd)])
    return json.loads((run / "report.json").read_text())


def _trials(run):
    with (run / "trials.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    # docs/rundir.md: a missing value (NaN) is an empty field
    return {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0]}


def _claim(doc, i):
    (c,) = [c for c in doc["claims"] if c["id"] == i]
    return c


def test_json_shape(doc, dirs):
    assert set(doc) == {"format", "kind", "directory", "claims"}
    assert doc["format"] == 1 and doc["kind"] == "run"
    assert doc["directory"] == str(dirs[0])
    assert [c["id"] for c in doc["claims"]] == list(range(1, 12))
    for c in doc["claims"]:
        assert set(c) == {"id", "name", "paper", "statistic", "value", "verdict", "detail"}
        assert c["verdict"] in VERDICTS
        assert isinstance(c["name"], str) and c["paper"] and c["statistic"]
    md = (dirs[0] / "report.md").read_text()
    assert md.count("\n| ") >= 12 and "## 7. focusing" in md
    assert _claim(doc, 10)["verdict"] == "not measurable"  # uniform sensors


def test_convergence_and_uniformity(doc, dirs):
    run = dirs[0]
    summary = json.loads((run / "summary.json").read_text())
    t = _trials(run)
    c1 = _claim(doc, 1)
    assert c1["value"]["converged"] == int(summary["converged"])
    assert c1["value"]["readout_frozen"] == int(t["readout_change"][-1] == 0)
    c4 = _claim(doc, 4)
    if not summary["converged"]:
        assert c4["verdict"] == "not measurable"
        return
    sel = (t["end_timestep"] > summary["converged_timestep"]) & (t["goal"] >= 0)
    counts = np.bincount(t["goal"][sel].astype(int), minlength=25)
    e = counts.sum() / 25
    chi2 = float(((counts - e) ** 2 / e).sum())
    assert c4["value"]["trials"] == counts.sum()
    assert c4["value"]["chi2"] == pytest.approx(chi2)


def test_focusing_recomputed(doc, dirs):
    t = _trials(dirs[0])
    g = t["goal"][(t["end_timestep"] <= 100_000) & (t["goal"] >= 0)].astype(int)
    runs = 1
    for a, b in zip(g[:-1], g[1:], strict=True):
        runs += a != b
    p = np.bincount(g, minlength=25) / len(g)
    v = _claim(doc, 7)["value"]
    assert v["mean_run_length"] == pytest.approx(len(g) / runs)
    assert v["chance_run_length"] == pytest.approx(1 / (1 - (p**2).sum()))
    assert v["tau_xi"] == 5.0


def test_competence_per_success_recomputed(doc, dirs):
    with np.load(dirs[0] / "matches.npz") as z:
        goals, psi = z["goal"], z["psi"]
    seen = {}
    at10 = []
    for row, k in enumerate(goals):
        if seen.get(k, 0) == 10:
            at10.append(psi[row, k])
        seen[k] = seen.get(k, 0) + 1
    v = _claim(doc, 2)["value"]
    assert v["goals_reaching_10"] == len(at10)
    assert v["psi_at_success_10"] == pytest.approx(np.mean(at10))


def test_ring_first_recomputed(doc, dirs):
    t = _trials(dirs[0])
    first = {}
    for k, p, end in zip(t["goal"], t["psi"], t["end_timestep"], strict=True):
        if k >= 0 and p >= 0.9 and int(k) not in first:
            first[int(k)] = end
    ring = [k for k in first if k // 5 in (0, 4) or k % 5 in (0, 4)]
    inner = [k for k in first if k not in ring]
    wins = [
        1.0 if first[a] < first[b] else 0.5 if first[a] == first[b] else 0.0
        for a in ring
        for b in inner
    ]
    v = _claim(doc, 8)["value"]
    assert v["p_ring_first"] == pytest.approx(np.mean(wins))
    assert v["learnt_goals"] == len(first)


def _t_learnt(psi, ts):
    starts = []
    for k in range(psi.shape[1]):
        col = np.round(psi[:, k], 4)
        below = np.flatnonzero(col < col.max())
        i = 0 if below.size == 0 else below[-1] + 1
        starts.append(ts[min(i, len(ts) - 1)])
    return max(starts)


def _match_curve(run, lo, hi):
    with np.load(run / "matches.npz") as z:
        ts, goal, touch = z["timestep"], z["goal"], z["touch"]
    sel = (ts >= lo) & (ts <= hi) & (touch.sum(axis=1) > 0)
    means = [touch[sel & (goal == k)].mean(axis=0) for k in range(25) if (sel & (goal == k)).any()]
    return np.mean(means, axis=0)


def test_touch_profile_and_easy_before_hard_recomputed(doc, dirs):
    run, rnd = dirs
    with np.load(run / "matches.npz") as z:
        t_learnt = _t_learnt(z["psi"], z["timestep"])
    curve = _match_curve(run, t_learnt - 150_000, t_learnt + 3_000)
    v6 = _claim(doc, 6)["value"]
    assert v6["most_touched_sensor"] == int(np.argmax(curve))
    assert v6["left_min_sensor"] == 4 + int(np.argmin(curve[4:11]))
    assert v6["right_min_sensor"] == 19 + int(np.argmin(curve[19:26]))
    with np.load(rnd / "random_touch.npz") as z:
        prof = z["touch_sum_when_touched"] / z["touched_steps"]
    assert v6["random_most_touched_sensor"] == int(np.argmax(prof))
    v9 = _claim(doc, 9)["value"]
    assert v9["r_final"] == pytest.approx(np.corrcoef(curve, prof)[0, 1])
    first = _match_curve(run, 1, 10_000)
    assert v9["r_first_window"] == pytest.approx(np.corrcoef(first, prof)[0, 1])
    assert v9["r_first_vs_final"] == pytest.approx(np.corrcoef(first, curve)[0, 1])
    verdict = _claim(doc, 9)["verdict"]
    assert verdict == (
        "holds" if v9["r_first_window"] > v9["r_first_vs_final"] else "does not hold"
    )


def test_grid_organisation_recomputed(doc, dirs):
    with np.load(dirs[0] / "snapshots.npz") as z:
        w = z["som_weights"][-1].astype(float).reshape(25, 20, 20)
    prof = np.clip(w, 0, None).sum(axis=1)
    centre = prof @ (np.arange(20) / 19) / prof.sum(axis=1)
    rows, cols = np.divmod(np.arange(25), 5)
    from scipy.stats import spearmanr

    best = max(abs(spearmanr(centre, rows + cols)[0]), abs(spearmanr(centre, rows - cols)[0]))
    assert _claim(doc, 11)["value"]["rho_centre"] == pytest.approx(best)


def test_without_random_run_claim9_not_measurable(dirs, tmp_path):
    d = report.report_run(dirs[0])
    assert _claim(d, 9)["verdict"] == "not measurable"
    assert "random_most_touched_sensor" not in _claim(d, 6)["value"]


def test_bad_input_is_one_line_error(dirs, tmp_path, capsys):
    run, rnd = dirs
    cases = [
        [str(tmp_path / "missing")],
        [str(tmp_path)],  # an empty directory
        [str(rnd)],  # a random-behaviour run is not a learning run
        [str(run), "--random-run", str(run)],  # not a random run
    ]
    for args in cases:
        assert main(["report", *args]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("mjgoals report: error:") and "\n" not in err, err
    assert not (tmp_path / "report.json").exists()


@pytest.mark.slow
def test_sweep_report(tmp_path):
    sweep = tmp_path / "sweep"
    _run(
        [
            "sweep",
            "--out",
            str(sweep),
            "--seeds",
            "2",
            "--grid",
            "predictor.tau_xi=5,1",
            "--mode",
            "kinematic",
            "--timesteps",
            "20000",
            "--workers",
            "1",
            "--no-progress",
        ]
    )
    _run(["report", str(sweep)])
    doc = json.loads((sweep / "report.json").read_text())
    assert doc["kind"] == "sweep" and doc["format"] == 1
    c7 = _claim(doc, 7)
    assert set(c7["value"]) == {"tau_xi=5", "tau_xi=1"}
    # the per-seed values match the single-run reports of the same runs
    runs = sorted((sweep / "runs").iterdir())
    for point, tau in (("tau_xi=5", 5.0), ("tau_xi=1", 1.0)):
        vals = []
        for r in runs:
            single = report.report_run(r)
            if _claim(single, 7)["value"]["tau_xi"] == tau:
                vals.append(_claim(single, 7)["value"]["mean_run_length"])
        s = c7["value"][point]["mean_run_length"]
        assert s["n"] == 2 and s["mean"] == pytest.approx(np.mean(vals))
        assert s["sd"] == pytest.approx(np.std(vals, ddof=1))
        assert c7["value"][point]["runs_holding"].endswith("/2")
    for c in doc["claims"]:
        assert c["verdict"] in VERDICTS
        json.dumps(c["value"])  # plain JSON
        assert not any(isinstance(x, float) and math.isnan(x) for x in c["value"].values())
