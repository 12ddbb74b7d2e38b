"""CSV files keep their documented column types whatever the data: pandas and polars read
every documented column with its documented dtype (integral floats, all-NaN columns
included), and floats are written at full round-trip precision (docs/rundir.md)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.run.rundir import (
    BENCHMARK,
    BENCHMARK_COLUMNS,
    TRIAL_COLUMNS,
    TRIALS,
    RunDir,
    benchmark_csv_bytes,
    write_table,
)
from mjgoals.run.runner import run

pd = pytest.importorskip("pandas")
pl = pytest.importorskip("polars")

FLOATS = ("psi", "xi", "som_change", "readout_change")
EVAL_INTS = ("goal", "has_target", "repeats", "successes")
EVAL_FLOATS = ("competence", "success_rate", "mean_steps")


def _cfg(*sets):
    return load_config(sets=["body.mode=kinematic", *sets])


def _check_dtypes(path: Path, ints, floats) -> None:
    df = pd.read_csv(path)
    t = pl.read_csv(path)
    for c in ints:
        assert df[c].dtype == np.int64, (path.name, c, df[c].dtype)
        assert t.schema[c] == pl.Int64, (path.name, c, t.schema[c])
    for c in floats:
        assert df[c].dtype == np.float64, (path.name, c, df[c].dtype)
        assert t.schema[c] == pl.Float64, (path.name, c, t.schema[c])


@pytest.fixture(scope="module")
def random_run(tmp_path_factory) -> Path:
    """Random behaviour: no goals (psi, xi all NaN), nothing learns (changes all 0)."""
    out = tmp_path_factory.mktemp("csv") / "rnd"
    run(_cfg("run.random=true", "run.timesteps=400"), out, progress=False)
    return out


@pytest.fixture(scope="module")
def learning_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("csv") / "run"
    run(_cfg("run.timesteps=1200", "run.seed=3"), out, progress=False)
    return out


def test_random_run_trials_csv_keeps_its_dtypes(random_run):
    trials = RunDir(random_run).trials()
    assert np.isnan(trials["psi"]).all() and (trials["som_change"] == 0).all()
    ints = [c for c in TRIAL_COLUMNS if c not in FLOATS]
    _check_dtypes(random_run / TRIALS, ints, FLOATS)
    df = pd.read_csv(random_run / TRIALS)
    assert df["psi"].isna().all() and (df["som_change"] == 0.0).all()
    assert pl.read_csv(random_run / TRIALS)["xi"].is_nan().all()


def test_learning_run_csvs_keep_their_dtypes(learning_run):
    ints = [c for c in TRIAL_COLUMNS if c not in FLOATS]
    _check_dtypes(learning_run / TRIALS, ints, FLOATS)
    _check_dtypes(
        learning_run / BENCHMARK,
        ("timestep", "n_targets"),
        [c for c in BENCHMARK_COLUMNS if c not in ("timestep", "n_targets")],
    )


def test_evaluation_csv_keeps_its_dtypes(learning_run, capsys):
    """success_rate and mean_steps read as integers when every rate was 0 or 1."""
    assert main(["evaluate", str(learning_run), "--repeats", "1", "--max-steps", "5"]) == 0
    capsys.readouterr()
    path = learning_run / "evaluation.csv"
    _check_dtypes(path, EVAL_INTS, EVAL_FLOATS)
    df = pd.read_csv(path)
    assert set(df["success_rate"]) <= {0.0, 1.0}  # integral rates, still floats


def test_floats_are_written_round_trip_exact(tmp_path):
    """A competence of 0.9999996 was written ``1`` (6 significant digits)."""
    rng = np.random.default_rng(5)
    values = [0.9999996, 1 - 2**-53, 5e-324, 2.0**53 + 2, 1e300, -0.0, 1 / 3]
    values += (rng.standard_normal(200) * 10.0 ** rng.integers(-300, 300, 200)).tolist()
    p = tmp_path / "t.csv"
    write_table(p, ["i", "x"], [(i, v) for i, v in enumerate(values)])
    text = p.read_text()
    assert "0.9999996\n" in text and "\n0,1\n" not in text
    back = [float(line.split(",")[1]) for line in text.splitlines()[1:]]
    assert back == values
    assert pd.read_csv(p)["x"].tolist() == values
    assert pl.read_csv(p)["x"].to_list() == values


def test_a_column_of_missing_floats_reads_as_float(tmp_path):
    """NaN and None in a float column are ``NaN``: an all-missing column is Float64 in polars
    (an all-empty one read as String) and float64 in pandas."""
    p = tmp_path / "t.csv"
    write_table(p, ["a", "b", "c", "s"], [(1, None, float("nan"), "x,y"), (2, None, 3.0, 'q"')])
    assert p.read_text().splitlines() == ["a,b,c,s", '1,NaN,NaN,"x,y"', '2,NaN,3.0,"q"""']
    _check_dtypes(p, ["a"], ["b", "c"])
    assert pd.read_csv(p)["s"].tolist() == ["x,y", 'q"']


def test_declared_types_win_over_the_values(tmp_path):
    p = tmp_path / "t.csv"
    write_table(p, ["n", "x"], np.array([[1.0, 2.0], [3.0, 4.0]]), types=("int", "float"))
    assert p.read_text() == "n,x\n1,2.0\n3,4.0\n"
    _check_dtypes(p, ["n"], ["x"])
    with pytest.raises(ValueError, match="declared int"):
        write_table(tmp_path / "u.csv", ["n"], [(0.5,)], types=("int",))
    write_table(tmp_path / "e.csv", ["a", "b"], [])  # no rows: nothing to infer
    assert (tmp_path / "e.csv").read_text() == "a,b\n"


def test_benchmark_csv_hand_without_targets_reads_as_float():
    """A NaN hand rate was ``nan``: polars reads a column mixing it with numbers as String."""
    rows = [(100, 0.5, 0.75, 100, float("nan"), 0.5), (200, 1.0, 1.0, 100, 0.25, 1.0)]
    data = benchmark_csv_bytes(rows)
    assert data.decode().splitlines()[1] == "100,0.5,0.75,100,NaN,0.5"
    t = pl.read_csv(io.BytesIO(data))
    assert t.schema["success_left"] == pl.Float64 and t.schema["success_rate"] == pl.Float64
    df = pd.read_csv(io.BytesIO(data))
    assert df["success_left"].dtype == np.float64 and df["timestep"].dtype == np.int64
