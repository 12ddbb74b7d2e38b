"""``mjgoals figures`` on small real runs: every figure and data file, numbers recomputed here."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.run.rundir import RunDir

STEMS = [
    "fig3a_sensors_per_goal",
    "fig3b_mean_sensor_activation",
    "fig4a_receptive_fields",
    "fig4b_target_postures",
    "fig5_focusing",
    "fig6_competence",
    "fig7_goal_formation",
    "fig8_duration_vs_age",
    "fig9_duration_vs_competence",
    "fig10_sensor_history",
]
UNEVEN = {"fig3a": "fig11a", "fig3b": "fig11b", "fig10": "fig12"}


def _run(out: Path, *sets: str) -> Path:
    from mjgoals.run.runner import run

    run(load_config(sets=["body.mode=kinematic", *sets]), out, progress=False)
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("figs")
    learnt = _run(base / "run", "run.timesteps=30000", "run.seed=3")
    rnd = _run(base / "random", "run.timesteps=8000", "run.seed=4", "run.random=true")
    rc = main(["figures", str(learnt), "--random-run", str(rnd)])
    assert rc == 0
    return learnt, rnd


def _csv(path: Path) -> dict[str, np.ndarray]:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return {
        h: np.array([float(r[i]) if r[i] else np.nan for r in rows[1:]])
        for i, h in enumerate(rows[0])
    }


def _t_learnt(psi: np.ndarray, ts: np.ndarray) -> int:
    """Independent plateau: last index where the 4-decimal psi is below its final maximum."""
    best = 0
    for k in range(psi.shape[1]):
        col = np.round(psi[:, k], 4)
        start = 0
        for i in range(len(col)):
            if col[i] < col.max():
                start = min(i + 1, len(col) - 1)
        best = max(best, int(ts[start]))
    return best


def test_every_png_and_data_file(runs):
    learnt, _ = runs
    fig = learnt / "figures"
    index = (fig / "index.html").read_text()
    for stem in STEMS:
        png = fig / f"{stem}.png"
        assert png.stat().st_size > 10_000, stem
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (fig / f"{stem}.csv").is_file() or (fig / f"{stem}.json").is_file(), stem
        assert f"src='{stem}.png'" in index
    assert json.loads((fig / "plateau.json").read_text())["sensor_layout"] == "uniform"


def test_numbers_match_logs(runs):
    learnt, rnd = runs
    rd = RunDir(learnt)
    m, tr, snaps = rd.matches(), rd.trials(), rd.snapshots()
    fig = learnt / "figures"
    t_learnt = _t_learnt(m["psi"], m["timestep"])
    assert json.loads((fig / "plateau.json").read_text())["t_learnt"] == t_learnt

    # Fig 3B: per goal mean touch at matches in the window, then mean over goals
    sel = (
        (m["timestep"] >= t_learnt - 150_000)
        & (m["timestep"] <= t_learnt + 3_000)
        & (m["touch"].sum(axis=1) > 0)
    )
    per_goal = [
        m["touch"][sel & (m["goal"] == k)].mean(axis=0)
        for k in range(25)
        if (sel & (m["goal"] == k)).any()
    ]
    f3b = _csv(fig / "fig3b_mean_sensor_activation.csv")
    np.testing.assert_allclose(f3b["mean_activation"], np.mean(per_goal, axis=0), rtol=1e-5)
    rt = RunDir(rnd).random_touch()
    np.testing.assert_allclose(
        f3b["random_mean_when_touched"],
        rt["touch_sum_when_touched"] / rt["touched_steps"],
        rtol=1e-5,
    )
    np.testing.assert_allclose(f3b["position"], np.arange(30) / 29, atol=1e-6)

    # Fig 6: 1000-timestep bins of psi over rows x goals
    f6 = _csv(fig / "fig6_competence.csv")
    keep = m["timestep"] <= t_learnt + 25_000
    for start, mean, lo, hi in zip(
        f6["bin_start"], f6["mean_psi"], f6["min_psi"], f6["max_psi"], strict=True
    ):
        rows = m["psi"][keep & (m["timestep"] >= start) & (m["timestep"] < start + 1000)]
        assert rows.mean() == pytest.approx(mean, rel=1e-5, abs=1e-9)
        assert rows.min() == pytest.approx(lo, abs=1e-6)
        assert rows.max() == pytest.approx(hi, abs=1e-6)
    assert f6["match_rows"].sum() == keep.sum()

    # Fig 8: duration of successful trials by per-goal success count
    ok = (tr["matched"] == 1) & (tr["end_timestep"] <= t_learnt + 50_000)
    age_of, by_age = {}, {}
    for g, d in zip(tr["goal"][ok], tr["duration"][ok], strict=True):
        a = age_of.get(g, 0)
        age_of[g] = a + 1
        by_age.setdefault(a, []).append(d)
    f8 = _csv(fig / "fig8_duration_vs_age.csv")
    assert list(f8["age"]) == sorted(by_age)
    np.testing.assert_allclose(
        f8["mean_duration"], [np.mean(by_age[a]) for a in sorted(by_age)], rtol=1e-5
    )

    # Fig 4A: the final SOM prototypes
    f4 = _csv(fig / "fig4a_receptive_fields.csv")
    w = snaps["som_weights"][-1].astype(float)
    np.testing.assert_allclose(
        f4["weight"],
        w[f4["goal"].astype(int), (f4["retina_row"] * 20 + f4["retina_col"]).astype(int)],
        rtol=1e-4,
        atol=1e-7,
    )

    # Fig 10: first window, timesteps 1..10000
    f10 = _csv(fig / "fig10_sensor_history.csv")
    sel = (m["timestep"] <= 10_000) & (m["touch"].sum(axis=1) > 0)
    per_goal = [
        m["touch"][sel & (m["goal"] == k)].mean(axis=0)
        for k in range(25)
        if (sel & (m["goal"] == k)).any()
    ]
    if per_goal:
        w0 = f10["window_first"] == 1
        np.testing.assert_allclose(f10["mean_activation"][w0], np.mean(per_goal, axis=0), rtol=1e-5)


def test_uneven_layout_figures_and_auto_random_run(tmp_path, capsys):
    from mjgoals.body.model import sensor_arclengths

    run = _run(tmp_path / "uneven", "run.timesteps=15000", "body.sensor_layout=uneven")
    assert main(["figures", str(run), "--random-timesteps", "3000"]) == 0
    fig = run / "figures"
    assert RunDir(fig / "random_run").config().body.sensor_layout == "uneven"
    # another --random-timesteps remakes the cached random run (one line); none reuses it
    capsys.readouterr()
    assert main(["figures", str(run), "--random-timesteps", "2000"]) == 0
    err = capsys.readouterr().err
    assert [ln for ln in err.splitlines() if "remaking" in ln]
    assert RunDir(fig / "random_run").summary()["timesteps"] == 2000
    assert main(["figures", str(run)]) == 0
    assert "remaking" not in capsys.readouterr().err
    assert RunDir(fig / "random_run").summary()["timesteps"] == 2000
    for stem in STEMS:
        head = stem.split("_", 1)[0]
        stem = stem.replace(head, UNEVEN.get(head, head), 1)
        assert (fig / f"{stem}.png").is_file(), stem
    f11b = _csv(fig / "fig11b_mean_sensor_activation.csv")
    np.testing.assert_allclose(f11b["position"], sensor_arclengths("uneven") / 8, atol=1e-6)


def test_missing_run_dir_is_one_line_error(tmp_path, capsys):
    assert main(["figures", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "not found" in err


def test_incomplete_run_dir_names_missing_file(runs, tmp_path, capsys):
    learnt, rnd = runs
    broken = tmp_path / "broken"
    shutil.copytree(learnt, broken, ignore=shutil.ignore_patterns("figures"))
    (broken / "matches.npz").unlink()
    assert main(["figures", str(broken), "--random-run", str(rnd)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "matches.npz" in err
    # a random run that is not one
    assert main(["figures", str(learnt), "--random-run", str(learnt)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "random_touch.npz" in err


def test_fig_names_any_uneven_layout():
    from mjgoals.analysis.figures import fig_names

    assert (
        fig_names("uneven_text")
        == fig_names("uneven")
        == {"3a": "fig11a", "3b": "fig11b", "10": "fig12"}
    )
    assert fig_names("uniform")["3a"] == "fig3a"


def test_centred_moving_average_like_r_filter():
    from mjgoals.analysis.data import moving_average

    x = np.arange(20, dtype=float) ** 2
    got = moving_average(x, 10)
    # R: stats::filter(x, rep(1/10, 10)) (sides = 2): y[i] = mean(x[i-4 .. i+5]), NA at the ends
    want = np.full(20, np.nan)
    for i in range(4, 15):
        want[i] = x[i - 4 : i + 6].mean()
    np.testing.assert_allclose(got, want)


def test_three_quarter_index_is_mid_prop_idx():
    from mjgoals.analysis.data import three_quarter_index

    def mid_prop_idx(m):  # analyze_sensors.R: rep(each sensor, 30), 1-based which(...)[1] / 30
        r = np.repeat(m, 30)
        return (np.flatnonzero(np.cumsum(r) >= 0.75 * r.sum())[0] + 1) / 30

    rng = np.random.default_rng(0)
    for _ in range(20):
        m = rng.random(30) * (rng.random(30) > 0.5)
        if m.sum() > 0:
            assert three_quarter_index(m) == pytest.approx(mid_prop_idx(m))
    # two goals crossing 3/4 in the same sensor are ordered by where within it
    a, b = np.zeros(30), np.zeros(30)
    a[[3, 10]] = [1.0, 3.0]
    b[[3, 10]] = [1.0, 1.0]
    assert three_quarter_index(b) < three_quarter_index(a)


def test_plateau_json_names_last_match_psi(runs):
    learnt, _ = runs
    plat = json.loads((learnt / "figures" / "plateau.json").read_text())
    assert "final_psi" not in plat
    m = RunDir(learnt).matches()
    np.testing.assert_allclose(plat["last_match_psi"], m["psi"][-1])


@pytest.mark.filterwarnings("error")
def test_short_run_figures_without_warnings(tmp_path, capsys):
    short = _run(tmp_path / "short", "run.timesteps=300")
    rnd = _run(tmp_path / "random", "run.timesteps=500", "run.random=true")
    assert main(["figures", str(short), "--random-run", str(rnd)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "10 figures" in err[0], err
    assert "not finished" not in (short / "figures" / "index.html").read_text()
    # a header-only trials.csv reads without numpy's "input contained no data" warning
    empty = _run(tmp_path / "empty", "run.timesteps=60")
    assert RunDir(empty).trials()["trial"].size == 0
    assert main(["figures", str(empty), "--random-run", str(rnd)]) == 0
    # an unfinished run gets a note; a random run is refused in one line
    summary = json.loads((short / "summary.json").read_text())
    (short / "summary.json").write_text(json.dumps({**summary, "finished": False}))
    assert main(["figures", str(short), "--random-run", str(rnd)]) == 0
    assert "has not finished" in (short / "figures" / "index.html").read_text()
    capsys.readouterr()
    assert main(["figures", str(rnd)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "pass it as --random-run" in err
