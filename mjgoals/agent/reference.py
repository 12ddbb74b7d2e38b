"""A plain-numpy reference of one agent timestep, written equation by equation.

It does what the compiled trial loop (``mjgoals.agent.kernel``) does, in the same order, but
with whole-array numpy expressions and no shared helpers, so the two can be checked against
each other (``tests/test_reference.py``). It is slow (about 0.1 ms per timestep) and is not
used by runs. Equation numbers are the paper's; ``docs/model.md`` has the trial loop and the
code-versus-paper switches.

State: two dicts of numpy arrays, copies of the agent's ``params`` and ``state`` records
(:func:`reference_state`); :func:`reference_step` updates the state dict in place.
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
    uniform_py,
)


def reference_state(agent) -> tuple[dict, dict]:
    """(params, state) dicts: copies of every field of ``agent``'s records (scalars as Python
    numbers, arrays as copies)."""

    def copy(rec):
        return {
            k: (v.copy() if (v := np.array(rec[k])).ndim else v.item()) for k in rec.dtype.names
        }

    return copy(agent.params[0]), copy(agent.state[0])


def _draw(s: dict, stream: int) -> float:
    c = int(s["rng_counter"][stream]) + 1
    s["rng_counter"][stream] = c
    return uniform_py(int(s["rng_key"][stream]), c)


def _kept_posture(p: dict, s: dict, posture: np.ndarray) -> np.ndarray:
    """The posture kept of the last body step, in command units."""
    if p["posture_memory"] == MEMORY_COMMAND:
        return s["command"].copy()  # the command before the joint limits clip it
    return (posture - p["lower"]) / p["scale"]  # u = (theta - lower) / scale


def reference_step(p: dict, s: dict, touch: np.ndarray, posture: np.ndarray, collided) -> int:
    """One timestep; returns REST_STEP, ACTIVE_STEP or TRIAL_END like the kernel."""
    s["timestep"] += 1
    # -- the last body step: touch retina and its change (paper Fig. 13)
    if s["body_stepped"] == 1:
        T = np.zeros((p["row_y"].size, p["col_x"].size))
        for i in np.flatnonzero(touch > p["touch_threshold"]):
            sx = 1e-5 + p["retina_sigma_x"] * touch[i]
            sy = 1e-5 + p["retina_sigma_y"] * touch[i]
            ex = np.exp(-((p["col_x"] - p["sensor_col_x"][i]) ** 2) / (2 * sx * sx))
            ey = np.exp(-((p["row_y"] - p["retina_sensor_y"]) ** 2) / (2 * sy * sy))
            T += np.outer(ey, ex)
        T = T.ravel()
        s["delta"] = T - s["image_prev"]
        s["image_prev"] = T
        # exploration restart at a self-collision of an active step's body step
        if collided and s["body_step_active"] == 1 and p["collision_restart"] == 1:
            start = _kept_posture(p, s, posture)
            s["osc_t"] = min(
                int(_draw(s, STREAM_RESTART) * p["restart_phases"]), int(p["restart_phases"]) - 1
            )
            s["freqs"] = np.array([_draw(s, STREAM_RESTART) for _ in range(s["freqs"].size)])
            s["noise"] = start
            s["osc_fresh"] = 0
            s["restarts"] += 1
        s["body_stepped"] = 0
    # -- reset window: zero SOM input, rest posture
    if s["reset_count"] < p["reset_window"]:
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
    # -- active step
    if s["learning"] == 1:
        s["discovered"][s["o"] > 0] = 1
    if s["goal_chosen"] == 0:
        if s["forced"] == CHOOSE:
            coin = _draw(s, STREAM_SELECTION)
            mask = s["discovered"] > 0 if p["discovered_only"] == 1 else np.ones_like(s["xi"], bool)
            if not mask.any():
                s["goal"] = -1
            elif p["selector_rule"] == SELECT_UNIFORM:  # every eligible goal 1 / count
                eligible = np.flatnonzero(mask)
                s["goal"] = int(eligible[min(int(coin * eligible.size), eligible.size - 1)])
            else:
                q = np.where(mask, np.exp((s["xi"] - s["xi"][mask].max()) / p["temperature"]), 0)
                cum = np.cumsum(np.where(mask, q / q.sum(), 0.0))  # eq. 7
                hit = np.flatnonzero(mask & (coin <= cum))
                s["goal"] = int(hit[0]) if hit.size else int(np.flatnonzero(mask)[-1])
        elif s["forced"] == NO_GOAL:
            s["goal"] = -1
        else:
            s["goal"] = int(s["forced"])
        s["goal_chosen"] = 1
        s["freqs"] = np.array([_draw(s, STREAM_EXPLORATION) for _ in range(s["freqs"].size)])
        s["noise"][:] = 0.0
        s["osc_t"], s["osc_fresh"] = 0, 1
    g = int(s["goal"])
    psi = s["psi"]
    if s["active_count"] == 0:
        s["prediction"] = psi[g] if g >= 0 else 0.0  # pred = psi . g
    mean_psi = psi.mean()
    # Goal Generator: x = positive (second) difference of the retina
    raw = (
        s["delta"] - s["delta_prev"] if p["input_change"] == INPUT_SECOND_DIFFERENCE else s["delta"]
    )
    s["delta_prev"] = s["delta"].copy()
    x = np.maximum(raw, 0.0)
    s["x"] = x
    win = -1
    s["o"][:] = 0.0
    # sums run in index order (cumsum), like the kernel: the paper rule can make prototypes
    # identical, and then rounding decides the winner
    norm2 = np.cumsum(x * x)[-1]  # 0 also when x is nonzero but too small to square
    if norm2 > 0.0:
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
    else:
        s["neighbourhood"][:] = 0.0
    if s["learning"] == 1 and win >= 0:
        if p["learning_rule"] == RULE_CODE:  # the code: gaussian neighbourhood
            rate = p["som_rate"] * (1.0 - (psi[g] if g >= 0 else 0.0))
            h = s["neighbourhood"]
        else:  # eq. 6: a hard neighbourhood of radius scale (1 - mean psi)
            rate = 1.0 - mean_psi
            radius = p["sigma_scale"] * (1.0 - mean_psi)
            d2 = ((p["grid"] - p["grid"][win]) ** 2).sum(axis=1)
            h = (d2 <= radius * radius).astype(float)
        f = rate * (1.0 - psi) * h
        s["W_som"] += f[:, None] * (s["x_hat"][None, :] - s["W_som"])
    # readout learning, eq. 12
    if (
        s["learning"] == 1
        and g >= 0
        and s["active_count"] > p["readout_learn_start"]
        and s["has_target"][g] == 1
        and mean_psi < p["readout_stop"]
    ):
        z = s["z"]
        deriv = 1.0 - z * z
        if p["readout_rectify"] == 1:
            deriv = np.where(z > 0.0, deriv, 0.0)
        s["W_out"] += p["readout_rate"] * np.outer((s["targets"][g] - z) * deriv, s["a"])
    s["active_count"] += 1
    matched = g >= 0 and s["o"][g] > 0.0  # eq. 17
    if matched or s["active_count"] >= p["goal_window"]:
        s["psi_before"] = psi.copy()
        s["ended_goal"], s["ended_matched"] = g, int(matched)
        s["ended_steps"] = s["active_count"]
        if s["learning"] == 1 and g >= 0:
            m = 1.0 if matched else 0.0
            err = m - s["prediction"]
            psi[g] += p["predictor_rate"] * err  # eq. 19
            s["xi"][g] += p["xi_rate"] * (-s["xi"][g] + max(err, 0.0))  # eq. 20
            if matched:  # eqs. 15-16
                if p["target_rate"] == TRATE_MATCH_MEAN:
                    rate = 1.0 - s["match_mean"][g]
                else:
                    rate = 1.0 - psi[g]
                kept = _kept_posture(p, s, posture)
                if s["has_target"][g] == 0:
                    s["targets"][g] = kept
                    s["has_target"][g] = 1
                else:
                    s["targets"][g] += rate * (kept - s["targets"][g])
            s["match_mean"][g] += p["match_decay"] * (m - s["match_mean"][g])
        s["goal_chosen"], s["active_count"], s["reset_count"] = 0, 0, 0
        for k in ("pot", "a", "z", "noise", "image_prev"):
            s[k][:] = 0.0
        return TRIAL_END
    # motor command: reservoir (eqs. 8-9), readout (eq. 11), trajectory (eq. 13), mix (eq. 14)
    drive = p["W_rr_T"].T @ s["a"]
    if g >= 0:
        drive = drive + p["W_gr"][g]
    s["pot"] += p["h"] * (-s["pot"] + drive)
    s["a"] = np.maximum(np.tanh(s["pot"]), 0.0)
    z = np.tanh(s["W_out"] @ s["a"])
    s["z"] = np.maximum(z, 0.0) if p["readout_rectify"] == 1 else z
    if s["osc_fresh"] == 1:
        s["osc_fresh"] = 0
    else:
        phase = 2 * np.pi * s["freqs"] * s["osc_t"] / p["beta"]
        if p["noise"] == NOISE_LEAKY_TANH:
            n = s["noise"]
            s["noise"] = np.tanh(n + 0.01 * (-n - 5.0 * np.sin(phase + np.pi)))
        else:
            s["noise"] = np.cos(phase + np.pi)
        s["osc_t"] += 1
    if s["exploration"] == 0:
        m = 1.0
    elif g < 0:
        m = 0.0
    elif p["mix_weight"] == MIX_MATCH_MEAN:
        m = s["match_mean"][g]
    else:
        m = psi[g]
    s["command"] = m * s["z"] + (1.0 - m) * s["noise"]
    s["action"] = p["lower"] + s["command"] * p["scale"]
    s["body_stepped"], s["body_step_active"] = 1, 1
    return ACTIVE_STEP
