"""Agents that learn on the body, behind one interface (docs/agents.md).

``AGENTS`` maps each ``agent.name`` of the config to the module that implements it; each module
defines one class satisfying :class:`mjgoals.agents.base.BodyAgent` and names it ``AGENT``, or,
when one module implements several agents, a dict ``AGENTS_HERE = {agent.name: class}``.
:func:`agent_class` imports the module on demand, so an optional agent (``rl``, which needs
stable-baselines3) costs nothing unless it is used.
"""

from __future__ import annotations

import importlib

from mjgoals.errors import UserError

AGENTS: dict[str, str] = {
    "intrinsic-goals": "mjgoals.agents.intrinsic_goals",
    "uniform-goals": "mjgoals.agents.intrinsic_goals",
    "random": "mjgoals.agents.intrinsic_goals",
    "babbling": "mjgoals.agents.babbling",
    "knowledge": "mjgoals.agents.knowledge",
    "rl": "mjgoals.agents.rl",
    "goal-babbling": "mjgoals.agents.goal_babbling",
}
"""agent.name -> module. The paper's agent and its two variants share the paper's runner."""

AGENT_NOTES: dict[str, str] = {
    "rl": (
        "a touch memory filled by a novelty-seeking PPO policy; the policy does not perform "
        "the recall"
    ),
}
"""What an agent's benchmark row is, where its name alone would mislead (shown with it in
comparisons, docs/agents.md)."""

PAPER_AGENTS = ("intrinsic-goals", "uniform-goals", "random")
"""Agents whose hot loop is the paper's trial loop with its per-trial records
(mjgoals.run.paper_job); the others learn through their own ``learn`` on a
:class:`mjgoals.agents.base.TrainingBody` (mjgoals.run.agent_job); one runner for all."""


def agent_class(name: str):
    """The class implementing agent ``name`` (a UserError naming the choices if unknown, or
    naming the missing extra if its dependencies are not installed)."""
    if name not in AGENTS:
        raise UserError(f"unknown agent {name!r}; expected one of {', '.join(AGENTS)}")
    try:
        module = importlib.import_module(AGENTS[name])
    except ModuleNotFoundError as exc:
        if exc.name == AGENTS[name]:
            raise UserError(f"agent {name!r} is not part of this mjgoals ({exc.name})") from None
        if exc.name and not exc.name.startswith("mjgoals"):
            raise UserError(
                f"agent {name!r} needs the package {exc.name!r}: pip install 'mjgoals[{name}]'"
            ) from None
        raise
    here = getattr(module, "AGENTS_HERE", None)
    if here is not None:
        if name not in here:
            raise UserError(f"agent {name!r} is not implemented by {AGENTS[name]}")
        return here[name]
    return module.AGENT
