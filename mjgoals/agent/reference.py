"""A plain-numpy reference of one agent timestep, written section by section of the paper.

It does what the compiled trial loop (``mjgoals.agent.kernel``) does, in the same order, but
with whole-array numpy expressions and none of the kernel's code, so the two can be checked
against each other (``tests/test_reference.py``). It is slow (about 0.1 ms per timestep) and is
not used by runs.

:func:`reference_step` is the trial loop (docs/model.md#the-trial-loop); each function it calls
is one part of the model, named after the section of ``docs/model.md`` that states it, and
carries the paper's equation numbers:

- Goal Generator (paper §4.1.1): :func:`encode_touch`, :func:`som_input`,
  :func:`som_activation` (eq. 4), :func:`som_learning` (eq. 6);
- Goal Selector (§4.1.2): :func:`mark_discovered`, :func:`choose_goal` (eq. 7);
- Motor Controller (§4.1.3): :func:`reservoir_step` (eqs. 8-9), :func:`readout` (eq. 11),
  :func:`readout_learning` (eq. 12), :func:`fresh_trajectory`, :func:`trajectory_step`
  (eq. 13), :func:`restart_trajectory`, :func:`command` (eq. 14), :func:`kept_posture`,
  :func:`remember_posture` (eqs. 15-16);
- Predictor (§4.1.4): :func:`goal_matched` (eq. 17), :func:`predict` (eq. 18),
  :func:`update_competence` (eqs. 19-20);
- the trial's parts: :func:`reset_step`, :func:`start_trial`, :func:`end_trial`.

State: two dicts of numpy arrays, copies of the agent's ``params`` and ``state`` records
(:func:`reference_state`), called ``p`` and ``s`` below; the functions update ``s`` in place.
Shapes: N goals, S touch sensors, J joints, n reservoir units, D = rows x cols retina pixels.
"""

from __future__ import annotations

import numpy as np

from mjgoals.agent.goal_generator import SOM_TIE
from mjgoals.agent.state import (
    ACTIVE_STEP,
    CHOOSE,
    INPUT_SECOND_DIFFERENCE,
    MEMORY_COMMAND,
    MIX_MATCH_MEAN,
    NO_GOAL,
    NOISE_LEAKY_TANH,
    REST_STEP,
    RULE_CODE,
    SELECT_UNIFORM,
    STREAM_EXPLORATION,
    STREAM_RESTART,
    STREAM_SELECTION,
    TRATE_MATCH_MEAN,
    TRIAL_END,
    splitmix_draw,
)


def reference_state(agent) -> tuple[dict, dict]:
    """(params, state) dicts: copies of every field of ``agent``'s records (scalars as Python
    numbers, arrays as copies)."""

    def copy(rec):
        return {
            k: (v.copy() if (v := np.array(rec[k])).ndim else v.item()) for k in rec.dtype.names
        }

    return copy(agent.params[0]), copy(agent.state[0])


# ----------------------------------------------------------------------------- the trial loop
def reference_step(p: dict, s: dict, touch: np.ndarray, posture: np.ndarray, collided: bool) -> int:
    """One timestep (docs/model.md#the-trial-loop); returns REST_STEP, ACTIVE_STEP or TRIAL_END
    like the kernel.

    ``touch`` (S,) and ``posture`` (J,) radians are the last body step's; ``collided``: whether
    that body step self-collided.
    """
    s["timestep"] += 1
    if s["body_stepped"] == 1:
        after_body_step(p, s, touch, posture, collided)
    if s["reset_count"] < p["reset_window"]:
        return reset_step(p, s)
    return active_step(p, s, posture)


def active_step(p: dict, s: dict, posture: np.ndarray) -> int:
    """A timestep of the goal window (docs/model.md#the-trial-loop, steps 4-8): goal choice at
    the trial start, the Goal Generator and the learning of the SOM and the readout, then
    either the trial end (``posture`` (J,) radians gives the kept posture) or the motor
    command; returns TRIAL_END or ACTIVE_STEP."""
    if s["learning"] == 1:
        mark_discovered(s)
    if s["goal_chosen"] == 0:
        start_trial(p, s)
    g = int(s["goal"])
    if s["active_count"] == 0:
        s["prediction"] = predict(s, goal=g)
    mean_psi = s["psi"].mean()
    win = som_activation(p, s, x=som_input(p, s), mean_psi=mean_psi)
    if s["learning"] == 1 and win >= 0:
        som_learning(p, s, win=win, goal=g, mean_psi=mean_psi)
    if s["learning"] == 1 and g >= 0:
        readout_learning(p, s, goal=g, mean_psi=mean_psi)
    s["active_count"] += 1
    matched = goal_matched(s, goal=g)
    if matched or s["active_count"] >= p["goal_window"]:
        end_trial(p, s, goal=g, matched=matched, posture=posture)
        return TRIAL_END
    reservoir_step(p, s, goal=g)
    readout(p, s)
    trajectory_step(p, s)
    command(p, s, goal=g)
    return ACTIVE_STEP


def after_body_step(
    p: dict, s: dict, touch: np.ndarray, posture: np.ndarray, collided: bool
) -> None:
    """The timestep after a body step (docs/model.md#the-trial-loop, step 2): encode its touch
    (S,) and, if it was an active step's and self-collided, restart the random trajectory from
    the kept posture of ``posture`` (J,) radians."""
    encode_touch(p, s, touch)
    if collided and s["body_step_active"] == 1 and p["collision_restart"] == 1:
        restart_trajectory(p, s, posture)
    s["body_stepped"] = 0


def reset_step(p: dict, s: dict) -> int:
    """A timestep of the reset window (docs/model.md#the-trial-loop, step 3): the SOM input is
    0 and forgotten, the command is the rest posture; returns REST_STEP."""
    s["neighbourhood"][:] = 0.0
    s["o"][:] = 0.0
    s["delta_prev"][:] = 0.0
    if s["reset_count"] == 0:
        s["trial_start"] = s["timestep"]
    s["reset_count"] += 1
    s["action"] = p["rest"].copy()
    s["command"] = (p["rest"] - p["lower"]) / p["scale"]
    s["body_stepped"], s["body_step_active"] = 1, 0
    return REST_STEP


def start_trial(p: dict, s: dict) -> None:
    """The trial's first active step (docs/model.md#the-trial-loop, step 4): its goal (or the
    forced one) and a fresh random trajectory."""
    if s["forced"] == CHOOSE:
        s["goal"] = choose_goal(p, s)
    elif s["forced"] == NO_GOAL:
        s["goal"] = -1
    else:
        s["goal"] = int(s["forced"])
    s["goal_chosen"] = 1
    fresh_trajectory(s)


def end_trial(p: dict, s: dict, *, goal: int, matched: bool, posture: np.ndarray) -> None:
    """The trial's end (docs/model.md#the-trial-loop, step 7): competence (eqs. 19-20), the
    goal-posture memory (eqs. 15-16, from the kept posture of ``posture`` (J,) radians) and the
    match average of a learning trial with a goal; then the reservoir, readout output, random
    trajectory and touch image go back to 0."""
    s["psi_before"] = s["psi"].copy()
    s["ended_goal"], s["ended_matched"] = goal, int(matched)
    s["ended_steps"] = s["active_count"]
    if s["learning"] == 1 and goal >= 0:
        match = 1.0 if matched else 0.0
        update_competence(p, s, goal=goal, match=match)
        if matched:
            remember_posture(p, s, goal=goal, posture=posture)
        s["match_mean"][goal] += p["match_decay"] * (match - s["match_mean"][goal])
    s["goal_chosen"], s["active_count"], s["reset_count"] = 0, 0, 0
    for k in ("pot", "a", "z", "noise", "image_prev"):
        s[k][:] = 0.0


# ----------------------------------------------------------------------------- Goal Generator
def encode_touch(p: dict, s: dict, touch: np.ndarray) -> None:
    """The touch retina T (D,) of ``touch`` (S,) and its change ``delta = T_t - T_{t-1}``
    (Fig. 13; docs/model.md#touch-retina)."""
    image = np.zeros((p["row_y"].size, p["col_x"].size))
    for i in np.flatnonzero(touch > p["touch_threshold"]):
        sx = 1e-5 + p["retina_sigma_x"] * touch[i]
        sy = 1e-5 + p["retina_sigma_y"] * touch[i]
        ex = np.exp(-((p["col_x"] - p["sensor_col_x"][i]) ** 2) / (2 * sx * sx))
        ey = np.exp(-((p["row_y"] - p["sensor_row_y"][i]) ** 2) / (2 * sy * sy))
        image += np.outer(ey, ex)
    image = image.ravel()
    s["delta"] = image - s["image_prev"]
    s["image_prev"] = image


def som_input(p: dict, s: dict) -> np.ndarray:
    """The SOM input x (D,): the positive part of the retina's second difference (the code) or
    of its first difference (the paper) (docs/model.md#som-input)."""
    if p["input_change"] == INPUT_SECOND_DIFFERENCE:
        raw = s["delta"] - s["delta_prev"]
    else:
        raw = s["delta"]
    s["delta_prev"] = s["delta"].copy()
    x = np.maximum(raw, 0.0)
    s["x"] = x
    return x


def som_activation(p: dict, s: dict, *, x: np.ndarray, mean_psi: float) -> int:
    """The SOM's response to ``x`` (D,): activation y (N,) (eq. 4), winner, neighbourhood (N,)
    and the thresholded goal-outcome pattern o (N,) (docs/model.md#activation). Returns the
    winner, or -1 if x is 0 (then o = 0)."""
    s["o"][:] = 0.0
    # sums run in index order (cumsum), like the kernel: the paper rule can make prototypes
    # identical, and then rounding decides the winner
    norm2 = np.cumsum(x * x)[-1]  # 0 also when x is nonzero but too small to square
    if not norm2 > 0.0:
        s["neighbourhood"][:] = 0.0
        return -1
    s["x_hat"] = x / np.sqrt(norm2)
    W = s["W_som"]
    dot = np.cumsum(W * s["x_hat"][None, :], axis=1)[:, -1]
    s["y"] = dot - 0.5 * np.cumsum(W * W, axis=1)[:, -1]  # eq. 4
    win = int(np.flatnonzero(s["y"] >= s["y"].max() - SOM_TIE)[0])  # ties: lowest index
    sigma = max(p["sigma_base"] + p["sigma_scale"] * (1.0 - mean_psi), 1e-6)
    d2 = ((p["grid"] - p["grid"][win]) ** 2).sum(axis=1)
    s["neighbourhood"] = np.exp(-d2 / (2 * sigma * sigma))
    if s["y"][win] > p["match_threshold"]:
        s["o"][win] = 1.0
    return win


def som_learning(p: dict, s: dict, *, win: int, goal: int, mean_psi: float) -> None:
    """The prototypes W_som (N, D) move towards x̂ around the winner ``win``: the code's
    gaussian neighbourhood at rate 0.25 (1 - psi of ``goal``), or the paper's hard radius at
    rate 1 - mean psi (eq. 6) (docs/model.md#som-learning)."""
    psi = s["psi"]
    if p["learning_rule"] == RULE_CODE:
        rate = p["som_rate"] * (1.0 - (psi[goal] if goal >= 0 else 0.0))
        h = s["neighbourhood"]
    else:
        rate = 1.0 - mean_psi
        radius = p["sigma_scale"] * (1.0 - mean_psi)
        d2 = ((p["grid"] - p["grid"][win]) ** 2).sum(axis=1)
        h = (d2 <= radius * radius).astype(float)
    f = rate * (1.0 - psi) * h
    s["W_som"] += f[:, None] * (s["x_hat"][None, :] - s["W_som"])


# ----------------------------------------------------------------------------- Goal Selector
def mark_discovered(s: dict) -> None:
    """A goal whose unit was an above-threshold winner (o > 0, the previous step's) is
    discovered (docs/model.md#goal-selector)."""
    s["discovered"][s["o"] > 0] = 1


def choose_goal(p: dict, s: dict) -> int:
    """The trial's goal, drawn over the discovered goals (the code) or all (the paper): softmax
    of xi / temperature (eq. 7) or uniform; -1 if no goal is eligible
    (docs/model.md#goal-selector). Draws one number of the selection stream."""
    coin = _draw(s, STREAM_SELECTION)
    mask = s["discovered"] > 0 if p["discovered_only"] == 1 else np.ones_like(s["xi"], bool)
    if not mask.any():
        return -1
    if p["selector_rule"] == SELECT_UNIFORM:  # every eligible goal 1 / count
        eligible = np.flatnonzero(mask)
        return int(eligible[min(int(coin * eligible.size), eligible.size - 1)])
    q = np.where(mask, np.exp((s["xi"] - s["xi"][mask].max()) / p["temperature"]), 0)
    cum = np.cumsum(np.where(mask, q / q.sum(), 0.0))  # eq. 7
    hit = np.flatnonzero(mask & (coin <= cum))
    return int(hit[0]) if hit.size else int(np.flatnonzero(mask)[-1])


# ----------------------------------------------------------------------------- Motor Controller
def reservoir_step(p: dict, s: dict, *, goal: int) -> None:
    """One Euler step of the leaky echo-state reservoir, potential r and activation a (n,)
    (eqs. 8-9; docs/model.md#reservoir): ``r += h (-r + W_rr a + W_gr g)``,
    ``a = [tanh(r)]^+``; no goal input if ``goal`` is -1."""
    drive = p["W_rr_T"].T @ s["a"]
    if goal >= 0:
        drive = drive + p["W_gr"][goal]
    s["pot"] += p["h"] * (-s["pot"] + drive)
    s["a"] = np.maximum(np.tanh(s["pot"]), 0.0)


def readout(p: dict, s: dict) -> None:
    """The readout z (J,) = tanh(W_out a), rectified in the paper (eq. 11;
    docs/model.md#readout)."""
    z = np.tanh(s["W_out"] @ s["a"])
    s["z"] = np.maximum(z, 0.0) if p["readout_rectify"] == 1 else z


def readout_learning(p: dict, s: dict, *, goal: int, mean_psi: float) -> None:
    """The readout W_out (J, n) learns towards the goal's stored posture d_g (J,) from the
    previous step's z and a: ``W_out += alpha ((d_g - z) * z') a^T`` (eq. 12), once past the
    first active steps, while mean psi is below the stop level and if the goal has a stored
    posture (docs/model.md#readout-learning)."""
    ready = (
        s["active_count"] > p["readout_learn_start"]
        and s["has_target"][goal] == 1
        and mean_psi < p["readout_stop"]
    )
    if not ready:
        return
    z = s["z"]
    deriv = 1.0 - z * z
    if p["readout_rectify"] == 1:
        deriv = np.where(z > 0.0, deriv, 0.0)
    s["W_out"] += p["readout_rate"] * np.outer((s["targets"][goal] - z) * deriv, s["a"])


def fresh_trajectory(s: dict) -> None:
    """A new random trajectory at a trial start: frequencies f ~ U[0, 1)^J, n = 0, phase
    index 0; it does not advance on this timestep (docs/model.md#random-trajectory). Draws J
    numbers of the exploration stream."""
    s["freqs"] = np.array([_draw(s, STREAM_EXPLORATION) for _ in range(s["freqs"].size)])
    s["noise"][:] = 0.0
    s["osc_t"], s["osc_fresh"] = 0, 1


def trajectory_step(p: dict, s: dict) -> None:
    """The random trajectory n (J,) advances one phase step (eq. 13;
    docs/model.md#random-trajectory): the paper's cosine or the code's leaky tanh oscillator.
    A freshly created trajectory stays put on its first timestep."""
    if s["osc_fresh"] == 1:
        s["osc_fresh"] = 0
        return
    phase = 2 * np.pi * s["freqs"] * s["osc_t"] / p["beta"]
    if p["noise"] == NOISE_LEAKY_TANH:
        n = s["noise"]
        s["noise"] = np.tanh(n + 0.01 * (-n - 5.0 * np.sin(phase + np.pi)))
    else:
        s["noise"] = np.cos(phase + np.pi)
    s["osc_t"] += 1


def restart_trajectory(p: dict, s: dict, posture: np.ndarray) -> None:
    """After a self-collision: the random trajectory restarts at the kept posture of
    ``posture`` (J,) radians, with new frequencies and a random phase index
    (docs/model.md#exploration-restart-at-a-self-collision). Draws 1 + J numbers of the restart
    stream."""
    start = kept_posture(p, s, posture)
    phases = int(p["restart_phases"])
    s["osc_t"] = min(int(_draw(s, STREAM_RESTART) * p["restart_phases"]), phases - 1)
    s["freqs"] = np.array([_draw(s, STREAM_RESTART) for _ in range(s["freqs"].size)])
    s["noise"] = start
    s["osc_fresh"] = 0
    s["restarts"] += 1


def command(p: dict, s: dict, *, goal: int) -> None:
    """The command u = m z + (1 - m) n (J,) in command units and the action
    ``lower + u * scale`` (J,) radians sent to the body (eq. 14; docs/model.md#command)."""
    if s["exploration"] == 0:
        m = 1.0
    elif goal < 0:
        m = 0.0
    elif p["mix_weight"] == MIX_MATCH_MEAN:
        m = s["match_mean"][goal]
    else:
        m = s["psi"][goal]
    s["command"] = m * s["z"] + (1.0 - m) * s["noise"]
    s["action"] = p["lower"] + s["command"] * p["scale"]
    s["body_stepped"], s["body_step_active"] = 1, 1


def kept_posture(p: dict, s: dict, posture: np.ndarray) -> np.ndarray:
    """The posture (J,) kept of the last body step, in command units: the command before the
    joint limits clip it (the code) or ``(posture - lower) / scale`` of the reached ``posture``
    (J,) radians (the paper) (docs/model.md#the-kept-posture)."""
    if p["posture_memory"] == MEMORY_COMMAND:
        return s["command"].copy()
    return (posture - p["lower"]) / p["scale"]


def remember_posture(p: dict, s: dict, *, goal: int, posture: np.ndarray) -> None:
    """At a matched trial's end the goal's stored posture d_g (J,) moves towards the kept
    posture of ``posture`` (J,) radians: ``d_g += (1 - r)(p - d_g)``, r the match average (the
    code) or the competence (the paper, tau_d = 1 / (1 - psi)); the first match stores p
    (eqs. 15-16; docs/model.md#goal-posture-memory)."""
    if p["target_rate"] == TRATE_MATCH_MEAN:
        rate = 1.0 - s["match_mean"][goal]
    else:
        rate = 1.0 - s["psi"][goal]
    kept = kept_posture(p, s, posture)
    if s["has_target"][goal] == 0:
        s["targets"][goal] = kept
        s["has_target"][goal] = 1
    else:
        s["targets"][goal] += rate * (kept - s["targets"][goal])


# ----------------------------------------------------------------------------- Predictor
def predict(s: dict, *, goal: int) -> float:
    """The predicted match pred = psi . g (eq. 18; docs/model.md#predictor); 0 without a
    goal."""
    return s["psi"][goal] if goal >= 0 else 0.0


def goal_matched(s: dict, *, goal: int) -> bool:
    """match = o . g (eq. 17; docs/model.md#predictor): the goal's unit is the thresholded
    winner."""
    return goal >= 0 and s["o"][goal] > 0.0


def update_competence(p: dict, s: dict, *, goal: int, match: float) -> None:
    """The goal's competence psi (eq. 19) and its leaky positive prediction error xi (eq. 20)
    after a trial whose match is ``match`` (0 or 1) (docs/model.md#predictor)."""
    err = match - s["prediction"]
    s["psi"][goal] += p["predictor_rate"] * err  # eq. 19
    s["xi"][goal] += p["xi_rate"] * (-s["xi"][goal] + max(err, 0.0))  # eq. 20


# ----------------------------------------------------------------------------- randomness
def _draw(s: dict, stream: int) -> float:
    """The next number in [0, 1) of random stream ``stream`` (docs/model.md#randomness)."""
    c = int(s["rng_counter"][stream]) + 1
    s["rng_counter"][stream] = c
    return float(splitmix_draw(np.uint64(s["rng_key"][stream]), np.uint64(c)))
