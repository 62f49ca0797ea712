"""The documentation: the site builds strictly, documents every option, and its results
pages come from compare output with the command, split, seeds and commit that made them."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import os
import pkgutil
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

import dpf_gym
from dpf_gym.evaluation.docs_pages import (
    HEADLINE_END,
    HEADLINE_START,
    DocsPagesError,
    compare_command,
    replace_headline,
    write_results_pages,
)

ROOT = Path(__file__).resolve().parents[1]

#: the packages and modules whose ``__all__`` is the public API
PUBLIC = (
    "dpf_gym",
    "dpf_gym.config",
    "dpf_gym.seeds",
    "dpf_gym.grid",
    "dpf_gym.geometry",
    "dpf_gym.outputs",
    "dpf_gym.sensors",
    "dpf_gym.physics",
    "dpf_gym.rendering",
    "dpf_gym.maps",
    "dpf_gym.planning",
    "dpf_gym.envs",
    "dpf_gym.agents",
    "dpf_gym.rl",
    "dpf_gym.evaluation",
)


def _hook():
    sys.path.insert(0, str(ROOT / "docs" / "hooks"))
    try:
        return importlib.import_module("generate")
    finally:
        sys.path.pop(0)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The site as ``mkdocs build --strict`` writes it (a warning fails the build)."""
    for module in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python"):
        pytest.importorskip(module, reason=f"{module} is not installed: pip install -e '.[docs]'")
    out = tmp_path_factory.mktemp("site")
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stderr[-4000:]}"
    return out


def _page(site: Path, name: str) -> str:
    return (site / name / "index.html").read_text()


def test_every_config_field_is_on_the_environments_page(site):
    from dpf_gym import config

    text = _page(site, "environments")
    classes = [type(f.default_factory()) for f in dataclasses.fields(config.EnvConfig)]
    names = [
        f.name for cls in [*classes, config.RandomWorldConfig] for f in dataclasses.fields(cls)
    ]
    missing = [n for n in names if f"<code>{n}</code>" not in text]
    assert not missing, f"config fields missing from docs/environments.md: {missing}"
    worlds = _page(site, "worlds")
    body = [f.name for f in dataclasses.fields(config.MovingBodyConfig)]
    assert not [n for n in body if f"<code>{n}</code>" not in worlds]


def test_every_agent_and_parameter_is_on_the_agents_page(site):
    from dpf_gym.agents import AGENTS

    text = _page(site, "agents")
    walk_fields = _hook().walk_fields
    missing = []
    for name, cls in AGENTS.items():
        takes = rf"<code>{name}</code>[^.:]*? takes? <code>{cls.Params.__name__}</code>"
        if not re.search(takes, text):
            missing.append(f"{name} (no '<!-- generate: agent_params {name} -->' in agents.md)")
        missing += [
            f"{name}: {field}"
            for field, _, _ in walk_fields(cls.Params)
            if f"<code>{field}</code>" not in text
        ]
    assert not missing, f"missing from docs/agents.md: {missing}"


def test_every_command_line_option_is_on_the_cli_page(site):
    text = _page(site, "cli")
    missing = []
    for command, parser in _hook()._subcommands().items():
        if f"dpf-gym {command}" not in text:
            missing.append(command)
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            missing += [
                f"{command} {o}" for o in action.option_strings if f"<code>{o}</code>" not in text
            ]
    assert not missing, f"missing from docs/cli.md: {missing}"


def test_every_registered_env_id_is_on_the_environments_page(site):
    import gymnasium as gym

    text = _page(site, "environments")
    ids = [i for i in gym.registry if i.startswith("dpf_gym/")]
    assert ids and not [i for i in ids if f"<code>{i}</code>" not in text]


def _undocumented(obj) -> bool:
    doc = inspect.getdoc(obj) or ""
    # a dataclass without a docstring gets its signature as one
    return not doc.strip() or (inspect.isclass(obj) and doc.startswith(f"{obj.__name__}("))


def test_every_module_has_a_docstring():
    missing = [
        info.name
        for info in pkgutil.walk_packages(dpf_gym.__path__, "dpf_gym.")
        if not info.name.rsplit(".", 1)[-1].startswith("_")
        and not (importlib.import_module(info.name).__doc__ or "").strip()
    ]
    assert not missing, f"modules without a docstring: {missing}"


def test_the_public_api_has_docstrings():
    """Every class and function in a public ``__all__`` says what it is: the API reference
    is built from these docstrings."""
    missing = []
    for module_name in PUBLIC:
        module = importlib.import_module(module_name)
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name)
            if (inspect.isclass(obj) or inspect.isfunction(obj)) and _undocumented(obj):
                missing.append(f"{module_name}.{name}")
    assert not missing, f"public names without a docstring: {sorted(set(missing))}"


# -- results pages ---------------------------------------------------------------------------


def test_the_stated_command_reproduces_the_plan():
    from dpf_gym.cli import build_parser
    from dpf_gym.evaluation import make_plan

    for args in (
        {},
        {"env_ids": ["Dynamic300x150-v0"], "episodes": 50},
        {"env_ids": ["Static300x150-v0"], "agents": ["astar", "dpf:switching=false"], "seed": 3},
        {"split": "tune", "ablations": False},
    ):
        plan = make_plan(note=lambda line: None, **args).to_json()
        command = compare_command(plan)
        parsed = build_parser().parse_args(shlex.split(command)[1:])
        again = make_plan(
            parsed.env_ids,
            parsed.agents.split(",") if parsed.agents else None,
            parsed.episodes,
            parsed.seed,
            note=lambda line: None,
            split=parsed.split,
            ablations=False if parsed.no_ablations else None,
        )
        assert again.to_json() == plan, command
    assert compare_command(make_plan(note=lambda line: None).to_json()) == "dpf-gym compare"


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A two-episode compare run with ``--docs`` into a folder holding a README."""
    from dpf_gym.cli import main

    root = tmp_path_factory.mktemp("project")
    (root / "README.md").write_text(
        f"# intro\n\n{HEADLINE_START}\nan old table\n{HEADLINE_END}\n\n## after\n"
    )
    argv = ["compare", "--env", "Static300x150-v0", "--agents", "astar,oracle"]
    argv += ["--episodes", "2", "--workers", "1", "--no-figures", "--quiet"]
    assert main([*argv, "--out", str(root / "out"), "--docs", str(root / "docs")]) == 0
    return root


def test_results_pages_state_command_split_seeds_and_commit(tiny_run):
    page = (tiny_run / "docs" / "results" / "Static300x150-v0.md").read_text()
    command = "dpf-gym compare --env Static300x150-v0 --episodes 2 --agents astar,oracle"
    assert f"`{command}`" in page
    assert "2 seeds of the **test** split, 1500000-1500001" in page
    assert re.search(r"at commit `([0-9a-f]{40}|unknown)", page)
    assert "Table I" in page and "oracle (privileged)" in page
    index = (tiny_run / "docs" / "results" / "index.md").read_text()
    assert "[Static300x150-v0](Static300x150-v0.md)" in index


def test_the_readme_headline_block_is_replaced(tiny_run):
    readme = (tiny_run / "README.md").read_text()
    assert "an old table" not in readme
    assert readme.startswith("# intro\n\n" + HEADLINE_START)
    assert readme.endswith(HEADLINE_END + "\n\n## after\n")
    block = readme.split(HEADLINE_START)[1].split(HEADLINE_END)[0]
    assert "| astar |" in block and "| oracle (privileged) |" in block
    assert "2 seeds of the **test** split" in block


def test_a_readme_without_markers_is_refused_and_nothing_written(tiny_run, tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("# no markers here\n")
    with pytest.raises(DocsPagesError, match="headline:start"):
        write_results_pages(tiny_run / "out", tmp_path / "docs", readme=readme)
    assert not (tmp_path / "docs").exists()
    assert readme.read_text() == "# no markers here\n"


def test_a_folder_without_a_summary_is_refused(tmp_path):
    with pytest.raises(DocsPagesError, match="summary.json not found"):
        write_results_pages(tmp_path, tmp_path / "docs")


def test_repeated_markers_are_refused():
    text = f"{HEADLINE_START}\n{HEADLINE_END}\n{HEADLINE_START}\n{HEADLINE_END}\n"
    with pytest.raises(DocsPagesError):
        replace_headline(text, "x")
