import math

import pytest

from mjgoals.config import (
    Config,
    ConfigError,
    from_dict,
    load_config,
    read_toml,
    to_dict,
    to_toml,
)


def test_defaults_are_the_reference_effective_values():
    c = Config()
    assert c.touch.sigma == 0.06 and c.goal_generator.learning_rate == 0.25
    assert c.motor_controller.reservoir_size == 200 and c.predictor.learning_rate == 0.35
    assert c.predictor.tau_xi == 5.0 and c.goal_selector.temperature == 0.01
    assert c.run.timesteps == 1_000_000 and c.n_goals == 25


def test_toml_round_trip(tmp_path):
    cfg = load_config(sets=["predictor.tau_xi=1", "body.mode=kinematic"], preset="paper")
    p = tmp_path / "c.toml"
    p.write_text(to_toml(cfg))
    assert load_config(p) == cfg
    assert from_dict(read_toml(p)) == cfg
    assert math.isinf(cfg.motor_controller.readout_stop_competence)


def test_paper_preset_switches_every_discrepancy():
    paper = load_config(preset="paper")
    base = load_config()  # the defaults, resolved (recall.rule: the agent's own)
    changed = {
        (s, k)
        for s, sec in to_dict(paper).items()
        for k, v in sec.items()
        if to_dict(base)[s][k] != v
    }
    assert changed == {
        ("motor_controller", "reservoir_size"),
        ("motor_controller", "readout_rectify"),
        ("motor_controller", "mix_weight"),
        ("motor_controller", "command_scale"),
        ("motor_controller", "target_rate"),
        ("motor_controller", "noise"),
        ("motor_controller", "readout_learn_start"),
        ("motor_controller", "readout_stop_competence"),
        ("motor_controller", "posture_memory"),
        ("goal_generator", "learning_rule"),
        ("goal_generator", "input_change"),
    }


@pytest.mark.parametrize(
    "sets, message",
    [
        (["predictor.nope=1"], "unknown key predictor.nope"),
        (["nosection.key=1"], "unknown config section [nosection]"),
        (["predictor.tau_xi=0.5"], "predictor.tau_xi = 0.5 is out of range"),
        (["predictor.tau_xi=abc"], "predictor.tau_xi must be a number"),
        (["run.timesteps=1.5"], "run.timesteps must be an integer"),
        (["body.mode=dynamic"], "body.mode must be one of"),
        (["run.stop_when_converged=maybe"], "must be true or false"),
        (["tau_xi=1"], "expected section.key=value"),
        (["motor_controller.reservoir_size=40"], "too small for 25 goals"),
    ],
)
def test_bad_values_give_one_line_errors(sets, message):
    with pytest.raises(ConfigError) as exc:
        load_config(sets=sets)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_fidelity_switches_default_to_the_code():
    mc = Config().motor_controller
    assert mc.collision_restart and mc.collision_restart_phases == 100
    assert mc.posture_memory == "command"
    paper = load_config(preset="paper").motor_controller
    assert paper.collision_restart  # the paper does not describe the restart
    assert paper.posture_memory == "reached"  # eqs. 15-16: "experienced postures"
    with pytest.raises(ConfigError, match="posture_memory must be one of command, reached"):
        load_config(sets=["motor_controller.posture_memory=clipped"])


def test_switch_codes_are_the_choice_positions():
    from mjgoals.agent import state
    from mjgoals.config import CHOICES, choice_code

    assert choice_code("motor_controller", "noise", "cosine") == 1 == state.NOISE_COSINE
    assert CHOICES[("motor_controller", "posture_memory")][state.MEMORY_REACHED] == "reached"
    assert CHOICES[("goal_generator", "learning_rule")][state.RULE_CODE] == "code"
    with pytest.raises(ConfigError, match="must be one of"):
        choice_code("motor_controller", "noise", "pink")


def test_bad_files(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[predictor\ntau_xi = ")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    typo = tmp_path / "typo.toml"
    typo.write_text("[predictor]\ntau_ksi = 2.0\n")
    with pytest.raises(ConfigError, match="unknown key predictor.tau_ksi"):
        load_config(typo)
    with pytest.raises(ConfigError, match="unknown preset"):
        load_config(preset="nature")


def test_config_command_prints_a_valid_config_file(tmp_path, capsys):
    from mjgoals.cli import main

    assert main(["config", "--preset", "paper", "--set", "predictor.tau_xi=1"]) == 0
    text = capsys.readouterr().out
    p = tmp_path / "c.toml"
    p.write_text(text)
    assert load_config(p) == load_config(preset="paper", sets=["predictor.tau_xi=1"])


def test_the_recall_rule_choices_are_every_agents_rules():
    from mjgoals.config import CHOICES, RECALL_RULES

    rules = {r for agent_rules in RECALL_RULES.values() for r in agent_rules}
    assert set(CHOICES[("recall", "rule")]) == rules | {"default"}
