"""Statistics of ``mjgoals compare --factor`` (mjgoals/compare/factorial.py): the arms' paired
tests on a synthetic factorial (the arms as ``evaluate_arms`` builds them, with hand-written
success values), matched recall, the Markdown paragraph, the figure; and "never" / "-" in the
"timesteps to" columns of compare.md and compare.csv."""

from __future__ import annotations

import copy
import json

import pytest
from test_compare import OPTS, fake_compare

from mjgoals.compare import aggregate_compare, table_rows, write_compare
from mjgoals.compare.factorial import (
    EXPLORATION,
    RECALL,
    factorial_pairs,
    factorial_record,
    factorial_statistics,
    recall_class,
)
from mjgoals.compare.markdown import (
    factorial_markdown,
    factorial_sentences,
    factorial_summary_lines,
    table,
)
from mjgoals.compare.plan import parse_factors, plan_arms
from mjgoals.compare.stats import NOT_SEPARATED, holm, pairwise_tests, smallest_p

FACTORS = ["recall.rule=som-winner,nearest-match", "recall.capacity=0,25"]
AGENTS = ["intrinsic-goals", "babbling"]


def make_fact(
    values: dict[str, list[float | None]],
    *,
    agents: list[str] = AGENTS,
    factors: list[str] = FACTORS,
    seeds: list[int] | None = None,
    goal_count: int = 25,
) -> dict:
    """``factorial.json``'s content for the arms of ``agents`` x ``factors`` (planned by
    plan_arms), each run's success at T (all targets; left = right = the same) from
    ``values`` (arm -> one value per seed; None: a run that did not finish)."""
    parsed = parse_factors(factors)
    arms, notes = plan_arms(tuple(agents), parsed)
    n = len(next(iter(values.values())))
    seeds = seeds if seeds is not None else [1000 + i for i in range(n)]
    out = {}
    for arm in arms:
        runs = []
        for seed, v in zip(seeds, values[arm.name], strict=True):
            row = {"run": f"{arm.agent}__{seed}", "seed": seed}
            if v is None:
                row["error"] = "not finished"
            else:
                row |= {"success_rate": v, "success_left": v, "success_right": v}
            runs.append(row)
        out[arm.name] = {
            "agent": arm.agent,
            "sets": list(arm.sets),
            "recall_class": recall_class(arm.agent, arm.sets, goal_count=goal_count),
            "runs": runs,
        }
    return factorial_record(
        out, agents=agents, factors=parsed, not_made=notes, goal_count=goal_count
    )


NOISE = [0.010, -0.012, 0.013, -0.009, 0.020, -0.018, 0.004, -0.006, 0.015, -0.016]


def clear_values(n: int = 10) -> dict[str, list[float]]:
    """nearest-match beats the paper agent's own recall on every seed; babbling at capacity 25
    beats the paper agent's nearest-match (matched recall) on every seed; babbling's capacity
    25 against its whole memory is noise."""
    own = [0.20 + 0.01 * i for i in range(n)]
    nm = [own[i] + 0.10 + 0.005 * i for i in range(n)]
    b25 = [nm[i] + 0.05 + 0.003 * i for i in range(n)]
    b = [b25[i] + NOISE[i % len(NOISE)] for i in range(n)]
    return {
        "intrinsic-goals": own,
        "intrinsic-goals[nearest-match]": nm,
        "babbling": b,
        "babbling[capacity=25]": b25,
    }


def _pairs(fact: dict, metric: str = "success") -> dict[tuple[str, str], dict]:
    return {(p["a"], p["b"]): p for p in fact["statistics"]["comparisons"][metric]["pairs"]}


# ----------------------------------------------------------------------------- statistics
def test_one_arm_better_on_every_seed_is_separated_noise_is_not():
    fact = make_fact(clear_values())
    st = fact["statistics"]
    assert set(st["comparisons"]) == {"success", "success_left", "success_right"}
    fam = st["comparisons"]["success"]
    pairs = _pairs(fact)
    # the family: each arm against its agent's own, and the agents at matched recall only
    assert list(pairs) == [
        ("intrinsic-goals[nearest-match]", "intrinsic-goals"),
        ("babbling[capacity=25]", "babbling"),
        ("intrinsic-goals[nearest-match]", "babbling[capacity=25]"),
    ]
    assert fam["family_size"] == 3
    clear = pairs[("intrinsic-goals[nearest-match]", "intrinsic-goals")]
    assert clear["kind"] == RECALL and clear["agent"] == "intrinsic-goals"
    assert clear["recall"] == "nearest-touch, memory of 25 vs som-winner"
    assert clear["n"] == 10 and clear["test"] == "wilcoxon"
    assert clear["wilcoxon_p"] == pytest.approx(smallest_p(10)) == pytest.approx(2 / 2**10)
    assert clear["smallest_holm_p"] == pytest.approx(3 * 2 / 2**10)
    assert clear["verdict"] == "intrinsic-goals[nearest-match] > intrinsic-goals"
    assert clear["ci95"][0] > 0
    explo = pairs[("intrinsic-goals[nearest-match]", "babbling[capacity=25]")]
    assert explo["kind"] == EXPLORATION
    assert explo["agents"] == AGENTS and explo["recall"] == "nearest-touch, memory of 25"
    assert explo["verdict"] == "intrinsic-goals[nearest-match] < babbling[capacity=25]"
    noise = pairs[("babbling[capacity=25]", "babbling")]
    assert noise["verdict"] == NOT_SEPARATED
    assert noise["holm_p"] >= 0.05
    # Holm over the family, by stats.holm (the comparison's own function)
    ps = [p["p"] for p in fam["pairs"]]
    assert [p["holm_p"] for p in fam["pairs"]] == pytest.approx(list(holm(ps)))
    # the arm's mean and bootstrap interval
    arm = st["per_arm"]["intrinsic-goals[nearest-match]"]["success"]
    assert arm["n"] == 10
    assert arm["mean"] == pytest.approx(sum(clear_values()["intrinsic-goals[nearest-match]"]) / 10)
    assert arm["ci95"][0] < arm["mean"] < arm["ci95"][1]


def test_differences_that_are_noise_are_not_separated():
    base = [0.30 + 0.02 * i for i in range(10)]
    values = {
        "intrinsic-goals": base,
        "intrinsic-goals[nearest-match]": [b + e for b, e in zip(base, NOISE, strict=True)],
        "babbling": base,
        "babbling[capacity=25]": [b - e for b, e in zip(base, NOISE, strict=True)],
    }
    fact = make_fact(values)
    for fam in fact["statistics"]["comparisons"].values():
        assert fam["family_size"] == 3
        assert all(p["verdict"] == NOT_SEPARATED for p in fam["pairs"])
        assert all(p["can_reach_alpha"] for p in fam["pairs"])
    text = " ".join(factorial_sentences(fact["statistics"]))
    assert ">" not in text and "<" not in text
    assert "not separated at n = 10" in text
    assert "they do not say whether exploration or recall drives a difference" in text
    assert "too few" not in text


def test_too_few_seeds_are_not_separated_and_say_the_smallest_p():
    values = {k: v[:3] for k, v in clear_values().items()}
    fact = make_fact(values)
    pairs = _pairs(fact)
    clear = pairs[("intrinsic-goals[nearest-match]", "intrinsic-goals")]
    assert clear["n"] == 3
    assert clear["mean_difference"] > 0 and clear["wilcoxon_p"] == 0.25 == smallest_p(3)
    assert clear["smallest_holm_p"] == 0.75 and not clear["can_reach_alpha"]
    assert all(p["verdict"] == NOT_SEPARATED for p in pairs.values())
    text = " ".join(factorial_sentences(fact["statistics"]))
    assert text.startswith("Only n = 3 paired seed(s), too few for the paired tests")
    assert "the smallest two-sided p 3 seed(s) allow is 0.250" in text
    assert (
        "no pair can reach α = 0.05 in this family: the smallest Holm p the seeds allow is" in text
    )
    assert ">" not in text.split("allow is 0.250", 1)[1]
    (line,) = factorial_summary_lines(fact)
    assert "no comparison separated at n = 3" in line and "0.750" in line


def test_matched_recall_is_the_paper_agents_goal_count():
    factors = ["recall.rule=som-winner,nearest-match", "recall.capacity=0,16,25"]
    agents = ["intrinsic-goals", "uniform-goals", "babbling", "goal-babbling"]
    arms, _ = plan_arms(tuple(agents), parse_factors(factors))

    def pairs(goal_count: int) -> list[tuple[str, str, str]]:
        rec = {
            a.name: {
                "agent": a.agent,
                "recall_class": recall_class(a.agent, a.sets, goal_count=goal_count),
            }
            for a in arms
        }
        return [(a, b, w["kind"]) for a, b, w in factorial_pairs(rec, agents)]

    ig, ug, nm = "intrinsic-goals", "uniform-goals", "[nearest-match]"
    within = [
        (ig + nm, ig, RECALL),
        (ug + nm, ug, RECALL),
        ("babbling[capacity=16]", "babbling", RECALL),
        ("babbling[capacity=25]", "babbling", RECALL),
        ("goal-babbling[capacity=16]", "goal-babbling", RECALL),
        ("goal-babbling[capacity=25]", "goal-babbling", RECALL),
    ]
    memory = [
        ("babbling", "goal-babbling", EXPLORATION),
        ("babbling[capacity=16]", "goal-babbling[capacity=16]", EXPLORATION),
        ("babbling[capacity=25]", "goal-babbling[capacity=25]", EXPLORATION),
    ]
    for goals in (25, 16):
        paper = [
            (ig, ug, EXPLORATION),
            (ig + nm, ug + nm, EXPLORATION),
            (ig + nm, f"babbling[capacity={goals}]", EXPLORATION),
            (ig + nm, f"goal-babbling[capacity={goals}]", EXPLORATION),
            (ug + nm, f"babbling[capacity={goals}]", EXPLORATION),
            (ug + nm, f"goal-babbling[capacity={goals}]", EXPLORATION),
        ]
        assert pairs(goals) == [*within, *paper, *memory]
    # som-winner is matched with nothing of a memory agent; a whole memory only with another
    assert recall_class("babbling", ["recall.capacity=0"], goal_count=25) == (
        "nearest-touch, whole memory"
    )
    assert recall_class("intrinsic-goals", [], goal_count=25) == "som-winner"
    assert recall_class("random", [], goal_count=25) == "random-trial"


def test_without_an_agents_own_arm_only_matched_arms_are_compared():
    # recall.rule=nearest-match alone: the paper agent's own recall is not an arm
    values = {k: v for k, v in clear_values().items() if k != "intrinsic-goals"}
    fact = make_fact(values, factors=["recall.rule=nearest-match", "recall.capacity=0,25"])
    assert list(fact["arms"]) == list(values)
    assert list(_pairs(fact)) == [
        ("babbling[capacity=25]", "babbling"),
        ("intrinsic-goals[nearest-match]", "babbling[capacity=25]"),
    ]


def test_a_seed_missing_from_an_arm_is_left_out_of_its_pairs():
    values = clear_values()
    values["babbling[capacity=25]"] = [None, *values["babbling[capacity=25]"][1:]]
    fact = make_fact(values)
    pairs = _pairs(fact)
    assert pairs[("intrinsic-goals[nearest-match]", "intrinsic-goals")]["n"] == 10
    assert pairs[("babbling[capacity=25]", "babbling")]["n"] == 9
    assert pairs[("intrinsic-goals[nearest-match]", "babbling[capacity=25]")]["n"] == 9
    assert fact["statistics"]["per_arm"]["babbling[capacity=25]"]["success"]["n"] == 9
    assert fact["arms"]["babbling[capacity=25]"]["paired_difference"]["per_seed"][0] is None


def test_an_arm_with_no_finished_run_is_not_tested_and_a_metric_absent_is_left_out():
    values = clear_values()
    values["babbling[capacity=25]"] = [None] * 10
    fact = make_fact(values)
    fam = fact["statistics"]["comparisons"]["success"]
    assert fam["family_size"] == 1  # only the paper agent's recall pair has seeds
    untested = [p for p in fam["pairs"] if p["n"] == 0]
    assert len(untested) == 2 and all(p["verdict"] == NOT_SEPARATED for p in untested)
    assert all(p["holm_p"] is None and p["smallest_holm_p"] is None for p in untested)
    for arm in fact["arms"].values():  # a benchmark without per-hand targets: no hand metric
        for r in arm["runs"]:
            r.pop("success_left", None)
            r["success_right"] = None
    st = factorial_statistics(fact["arms"], AGENTS, goal_count=25)
    assert list(st["comparisons"]) == ["success"]


def test_family_of_all_pairs_is_pairwise_tests():
    """The factorial's family function, given every pair, is the comparison's pairwise tests
    (one implementation of the tests, Holm and the verdict)."""
    from mjgoals.compare.stats import paired_family

    values = {k: {str(i): x for i, x in enumerate(v)} for k, v in clear_values().items()}
    names = list(values)
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
    assert paired_family(values, pairs) == pairwise_tests(values, names)


def test_statistics_are_deterministic():
    a = json.dumps(make_fact(clear_values()), sort_keys=True)
    b = json.dumps(make_fact(clear_values()), sort_keys=True)
    assert a == b


# ----------------------------------------------------------------------------- markdown
def test_paragraph_claims_what_the_tests_support():
    fact = make_fact(clear_values())
    text = " ".join(factorial_sentences(fact["statistics"]))
    assert "too few" not in text
    assert (
        "On success at T (all targets), the recall setting within an agent (arm − the agent's "
        "own): intrinsic-goals[nearest-match] > intrinsic-goals (intrinsic-goals[nearest-match]"
        " − intrinsic-goals +"
    ) in text
    assert "not separated at n = 10 (babbling[capacity=25] − babbling" in text
    assert (
        "On success at T (all targets), exploration at matched recall (agent − agent, same "
        "recall): intrinsic-goals[nearest-match] < babbling[capacity=25]"
    ) in text
    assert text.endswith(
        "So on success at T (all targets) the tests support that the recall setting changes it "
        "(intrinsic-goals[nearest-match] > intrinsic-goals), and that exploration changes it "
        "with recall held equal (intrinsic-goals[nearest-match] < babbling[capacity=25])."
    )
    # the noisy pair is never claimed
    assert "babbling[capacity=25] > babbling" not in text
    assert "babbling[capacity=25] < babbling" not in text
    md = factorial_markdown(fact)
    assert "| success at T (all targets) | recall, within intrinsic-goals |" in md
    assert "| success at T (all targets) | exploration, intrinsic-goals vs babbling |" in md
    assert "Matched recall: two agents' arms are matched" in md
    assert "![each arm's success at T, per seed, by agent](factorial.png)" in md
    lines = factorial_summary_lines(fact)
    assert len(lines) == 2
    assert lines[0].startswith(
        "factorial, success at T (all targets): intrinsic-goals[nearest-match] > intrinsic-goals"
    )


def test_paragraph_says_recall_only_when_exploration_is_not_separated():
    values = clear_values()
    # babbling at capacity 25 now equals the paper agent's nearest-match up to noise
    values["babbling[capacity=25]"] = [
        x + e for x, e in zip(values["intrinsic-goals[nearest-match]"], NOISE, strict=True)
    ]
    values["babbling"] = [
        x + 0.5 * e for x, e in zip(values["babbling[capacity=25]"], NOISE, strict=True)
    ]
    text = " ".join(factorial_sentences(make_fact(values)["statistics"]))
    assert text.endswith(
        "the tests support that the recall setting changes it (intrinsic-goals[nearest-match] > "
        "intrinsic-goals); no two agents are separated at matched recall (not separated, which "
        "is not evidence of equality)."
    )


def test_no_matched_arms_is_said():
    values = {"intrinsic-goals": [0.1] * 10, "intrinsic-goals[nearest-match]": [0.2] * 10}
    values |= {"random": [0.0] * 10}
    fact = make_fact(values, agents=["intrinsic-goals", "random"], factors=FACTORS[:1])
    text = " ".join(factorial_sentences(fact["statistics"]))
    assert "No two agents have arms at matched recall" in text


# ----------------------------------------------------------------------------- written files
def test_written_comparison_has_the_factorial_figure_table_and_json(tmp_path):
    out = tmp_path / "cmp"
    fake_compare(out)
    data = aggregate_compare(out)
    n = len(data["seeds"])
    values = {
        "intrinsic-goals": [0.2 + 0.1 * i for i in range(n)],
        "intrinsic-goals[nearest-match]": [0.3 + 0.1 * i for i in range(n)],
        "random": [0.01 * i for i in range(n)],
    }
    data["factorial"] = make_fact(
        values, agents=list(OPTS.agents), factors=FACTORS[:1], seeds=data["seeds"]
    )
    paths = write_compare(out, data)
    fig = out / "factorial.png"
    assert paths["factorial_figure"] == fig
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and fig.stat().st_size > 5000
    assert json.loads((out / "factorial.json").read_text()) == json.loads(
        json.dumps(data["factorial"])
    )
    saved = json.loads((out / "compare.json").read_text())["factorial"]
    assert saved["statistics"]["comparisons"]["success"]["family_size"] == 1
    md = (out / "compare.md").read_text()
    section = md.split("## Factorial: exploration x recall", 1)[1]
    assert "| intrinsic-goals[nearest-match] | recall.rule=nearest-match" in section
    assert "Only n = 3 paired seed(s)" in section
    assert "(factorial.png)" in section
    # the same input writes the same figure, byte for byte
    first = fig.read_bytes()
    write_compare(out, data)
    assert fig.read_bytes() == first


# ----------------------------------------------------------------------------- never / -
def test_timesteps_to_is_never_when_measured_and_dash_when_not(tmp_path):
    out = tmp_path / "cmp"
    fake_compare(out)
    data = aggregate_compare(out)
    # the first agent: measured, its seed-mean never reaches 90%; the second: no benchmark
    # (as on a body without one: no evaluation points, no success)
    first, second = data["agents"]
    s = data["per_agent"][first]["summary"]
    s["timesteps_to_90"] = None
    s["final_success_mean"] = min(s["final_success_mean"], 0.85)
    nob = copy.deepcopy(data["per_agent"][second])
    nob["timesteps"] = []
    nob["benchmark_success"] |= {"mean": None, "sd": None, "min": None, "max": None}
    nob["benchmark_success"]["per_seed"] = {}
    nob["summary"] |= {
        "final_success_mean": None,
        "final_success_sd": None,
        "timesteps_to_50": None,
        "timesteps_to_90": None,
    }
    data["per_agent"][second] = nob
    header, rows = table(data)
    col50, col90 = header.index("timesteps to 50%"), header.index("timesteps to 90%")
    by = {r[0]: r for r in rows}
    assert by[first][col90] == "never"
    assert by[second][col50] == "-" and by[second][col90] == "-"
    planned = {a: 3 for a in data["agents"]}
    csv_rows = {r[0]: r for r in table_rows(data["per_agent"], planned=planned)}
    assert csv_rows[first][5] == "never"
    assert csv_rows[second][4] is None and csv_rows[second][5] is None
