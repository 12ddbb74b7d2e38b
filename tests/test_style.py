"""The tree stays `ruff check` and `ruff format` clean (ruff is in the test extra)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _ruff() -> list[str]:
    exe = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    if not Path(exe).exists():
        pytest.fail("ruff is not installed: pip install -e '.[test]'")
    return [exe]


@pytest.mark.skipif(not (ROOT / "pyproject.toml").is_file(), reason="not in a source checkout")
@pytest.mark.parametrize("args", [["format", "--check", "."], ["check", "."]])
def test_ruff_is_clean(args):
    proc = subprocess.run([*_ruff(), *args], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """(module, names) of every import in ``path`` (top level and inside functions)."""
    import ast

    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.module, [a.name for a in node.names]))
    return out


def _package_modules():
    for path in sorted((ROOT / "mjgoals").rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        yield ".".join(rel.parts).removesuffix(".__init__"), path


CLI = ("mjgoals.cli", "mjgoals.__main__")
RUNNER = (
    "mjgoals.run.runner",
    "mjgoals.run.job",
    "mjgoals.run.paper_job",
    "mjgoals.run.agent_job",
    "mjgoals.run.fastloop",
    "mjgoals.run.agent_runner",
    "mjgoals.run.loader",
)
"""The runner and the hot loops it drives: what makes runs (and so never what reads them)."""


def _layering_problems(name: str, imports: list[tuple[str, list[str]]]) -> list[str]:
    """The one-way flow (config -> body + agent -> run -> run directory -> analysis and
    comparison, the CLI on top) broken by module ``name`` importing ``imports``."""
    bad = []
    is_cli = name in CLI or name.endswith(".cli")
    for module, names in imports:
        if not is_cli and (module in CLI or module.endswith(".cli")):
            bad.append(f"{name} imports the CLI module {module}")
        if name.startswith(("mjgoals.analysis", "mjgoals.compare")) and module in RUNNER:
            bad.append(f"{name} (analysis/comparison) imports the runner {module}")
        if name.startswith(
            ("mjgoals.agent.", "mjgoals.agents", "mjgoals.body", "mjgoals.benchmark")
        ) and (module == "mjgoals.run" or module.startswith("mjgoals.run.")):
            bad.append(f"{name} imports {module} (the runner's package)")
        if module.startswith("mjgoals"):
            bad += [f"{name} imports the private {module}.{n}" for n in names if n[0] == "_"]
    return bad


@pytest.mark.skipif(not (ROOT / "mjgoals").is_dir(), reason="not in a source checkout")
def test_module_layering():
    """The dependency rules of the developers' guide: no library module imports a CLI
    module; the analysis and the comparison (their CLIs too) never import the runner or its
    hot loops (a command that launches runs lives with the runs, mjgoals.run.cli); the agent,
    the agents, the body and the benchmark import nothing of the runner's package; no private
    name is imported across modules."""
    bad = []
    for name, path in _package_modules():
        bad += _layering_problems(name, _imports(path))
    assert not bad, "\n".join(bad)


@pytest.mark.skipif(not (ROOT / "mjgoals").is_dir(), reason="not in a source checkout")
def test_body_model_stays_inside_the_body_package():
    """The package speaks of a body through mjgoals.body's interface (docs/bodies.md): no module
    outside mjgoals/body imports the planar body's model module (its constants, its kinematics),
    and the agent packages import no body module but the interface itself."""
    bad = []
    for name, path in _package_modules():
        if name == "mjgoals.body" or name.startswith("mjgoals.body."):
            continue
        for module, names in _imports(path):
            if module == "mjgoals.body.model" or (module == "mjgoals.body" and "model" in names):
                bad.append(f"{name} imports mjgoals.body.model")
            if name.startswith(("mjgoals.agent.", "mjgoals.agents")) and module.startswith(
                "mjgoals.body."
            ):
                bad.append(f"{name} (an agent) imports the body module {module}")
    assert not bad, "\n".join(bad)


def test_the_layering_rules_catch_what_they_forbid():
    assert _layering_problems("mjgoals.benchmark.coverage", [("mjgoals.run.rundir", ["RunDir"])])
    assert _layering_problems("mjgoals.analysis.cli", [("mjgoals.run.runner", ["run"])])
    assert _layering_problems("mjgoals.analysis.videos", [("mjgoals.run.loader", ["x"])])
    assert _layering_problems("mjgoals.compare.plan", [("mjgoals.run.fastloop", ["x"])])
    assert _layering_problems("mjgoals.agents.base", [("mjgoals.run.state", ["Logs"])])
    assert _layering_problems("mjgoals.run.runner", [("mjgoals.run.cli", ["x"])])
    assert _layering_problems("mjgoals.run.rundir", [("mjgoals.body.model", ["_private"])])
    assert not _layering_problems("mjgoals.analysis.videos", [("mjgoals.run.checkpoint", ["x"])])
    assert not _layering_problems("mjgoals.run.cli", [("mjgoals.run.runner", ["run"])])
