"""The documentation and the code cannot drift apart where that can be checked.

* every ``import`` in a Python snippet of ``docs/*.md`` and ``README.md`` resolves;
* every ``flexjoint.x.y`` name cited in backticks exists;
* every ``--option`` shown with a ``flexjoint <command>`` exists in that command's parser;
* a snippet that runs the parallel tuning protocol has the ``__main__`` guard it needs;
* the random generator the docs name for episodes is the one the code uses;
* the environment's documented integrators and errors are the real ones.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"]
FENCE = re.compile(r"^([ \t]*)```([A-Za-z]*)\n(.*?)^[ \t]*```", re.S | re.M)


def _blocks(lang: str | None = None) -> list[tuple[Path, str, str]]:
    out = []
    for path in DOCS:
        for _indent, block_lang, body in FENCE.findall(path.read_text(encoding="utf-8")):
            if lang is None or block_lang == lang:
                out.append((path, block_lang, textwrap.dedent(body)))
    return out


#: Optional third-party packages a snippet may need (the test is skipped without them).
OPTIONAL = {"stable_baselines3", "torch", "dask_jobqueue", "dask", "distributed", "pandas", "pyarrow", "cvxpy",
            "clarabel", "optuna", "selenium", "dash", "panel", "bokeh", "pyit2fls"}


def _import(name: str) -> object:
    """Import ``name``; skip the test when an optional third-party package it needs is missing."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.split(".")[0] in OPTIONAL:
            pytest.skip(f"optional package {exc.name} not installed")
        raise


def _resolve(dotted: str) -> object:
    """Import the longest module prefix of ``dotted`` and get the rest as attributes."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.split(".")[0] in OPTIONAL:
                return None  # cited name lives in a module that needs an optional package
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_there_are_python_snippets_to_check() -> None:
    assert len(_blocks("python")) >= 3


@pytest.mark.parametrize(("path", "body"), [(p, b) for p, _, b in _blocks("python")],
                         ids=lambda v: v.name if isinstance(v, Path) else "")
def test_snippet_imports_resolve(path: Path, body: str) -> None:
    tree = ast.parse(body)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            module = _import(node.module)
            for alias in node.names:
                assert hasattr(module, alias.name), f"{path.name}: {node.module} has no {alias.name}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                _import(alias.name)


def test_cited_flexjoint_names_exist() -> None:
    cited = set()
    for path in DOCS:
        cited |= {(path.name, m) for m in re.findall(r"`(flexjoint(?:\.[A-Za-z_]\w*)+)", path.read_text("utf-8"))}
    assert len(cited) >= 10
    missing = []
    for name, dotted in sorted(cited):
        try:
            _resolve(dotted)
        except (ImportError, AttributeError):
            missing.append(f"{name}: {dotted}")
    assert not missing, missing


def _command_options() -> dict[str, set[str]]:
    from flexjoint.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {name: {o for a in p._actions for o in a.option_strings} for name, p in sub.choices.items()}


def test_documented_command_lines_use_real_options() -> None:
    options = _command_options()
    seen = 0
    problems = []
    for path in DOCS:
        text = path.read_text(encoding="utf-8")
        lines: list[tuple[str, str]] = []  # (command, text)
        for _indent, lang, body in FENCE.findall(text):
            if lang == "python":
                continue
            cmd = None
            for line in body.splitlines():
                m = re.search(r"\bflexjoint (simulate|analyze|tune|reproduce|arm|app)\b", line)
                if m:
                    cmd = m.group(1)
                elif not line.startswith((" ", "\t")):
                    cmd = None  # a synopsis continues on indented lines only
                if cmd is not None:
                    lines.append((cmd, line))
        for m in re.finditer(r"`flexjoint (simulate|analyze|tune|reproduce|arm|app)\b([^`]*)`", text):
            lines.append((m.group(1), m.group(2)))
        for cmd, line in lines:
            for opt in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", line):
                seen += 1
                if opt not in options[cmd]:
                    problems.append(f"{path.name}: flexjoint {cmd} {opt}")
    assert seen >= 20
    assert not problems, problems


def test_the_reference_options_the_readme_promises_exist() -> None:
    options = _command_options()
    for opt in ("--ref-amplitude", "--ref-frequency", "--ref-phase", "--ref-switch-time", "--ref-period"):
        assert opt in options["simulate"] and opt in options["tune"]
    assert "--amplitude" in options["simulate"]  # the disturbance's, unchanged


def test_parallel_protocol_snippets_are_guarded() -> None:
    from flexjoint.tuning.pipelines import _is_main_guard

    found = 0
    for path, _, body in _blocks("python"):
        tree = ast.parse(body)
        for stmt in tree.body:
            calls = [n for n in ast.walk(stmt) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
                     and n.func.id in ("tune_paper_protocol", "tune_protocols")]
            parallel_off = any(k.arg == "parallel" and isinstance(k.value, ast.Constant) and k.value.value is False
                               for c in calls for k in c.keywords)
            if calls and not parallel_off:
                found += 1
                assert _is_main_guard(stmt), f"{path.name}: {ast.unparse(stmt)[:60]!r} needs the __main__ guard"
    assert found >= 1


def test_the_documented_episode_generator_is_the_one_in_use() -> None:
    from flexjoint import Disturbance, simulate_batch

    # the code: an episode's draws are numpy.random.default_rng(seed)'s, PCG64
    assert type(np.random.default_rng(5).bit_generator).__name__ == "PCG64"
    res = simulate_batch(__import__("flexjoint").paper_preset("pd-pd"), seeds=5,
                         disturbance=Disturbance("uniform"), record=True)
    np.testing.assert_array_equal(res.disturbance_values[0, :4],
                                  np.random.default_rng(5).uniform([-10, -10], [10, 10], size=(4, 2)))
    # the docs: no other bit generator is named for it, and the seeds section names this one
    src = "\n".join(p.read_text("utf-8") for p in (ROOT / "src" / "flexjoint").rglob("*.py"))
    for path in DOCS:
        text = path.read_text(encoding="utf-8")
        for gen in re.findall(r"\b(Philox|MT19937|SFC64)\(", text):  # a generator written as code
            assert f"{gen}(" in src, f"{path.name} names {gen}, which flexjoint does not use"
    seeds = (ROOT / "docs" / "tuning.md").read_text(encoding="utf-8").split("## Seeds", 1)[1].split("##", 1)[0]
    assert "default_rng(seed)" in seeds and "PCG64" in seeds


def test_env_doc_integrators_and_errors() -> None:
    import gymnasium as gym

    import flexjoint  # noqa: F401 - registers the environment
    from flexjoint.errors import ConfigError
    from flexjoint.kernel import INTEGRATORS

    text = (ROOT / "docs" / "env.md").read_text(encoding="utf-8")
    row = next(line for line in text.splitlines() if line.startswith("| `integrator`"))
    accepts = row.split("|")[2]  # | keyword | accepts | default |
    assert re.findall(r'"(\w+)"', accepts) == list(INTEGRATORS)
    assert "every integrator" in text and all(f"`{name}`" in text for name in INTEGRATORS)
    assert "`TypeError`" in text
    with pytest.raises(TypeError, match="unexpected keyword argument"):
        gym.make("flexjoint/FlexibleJoint-v0", u_maximum=1)
    with pytest.raises(ConfigError):
        gym.make("flexjoint/FlexibleJoint-v0", reference="triangle")
    with pytest.raises(ConfigError):
        gym.make("flexjoint/FlexibleJoint-v0", plant={"mass": 1})
    with pytest.raises(ConfigError):
        gym.make("flexjoint/FlexibleJoint-v0", integrator="rk5")


def test_conventions_parameter_table() -> None:
    """docs/conventions.md's parameter table is PlantParams()'s defaults, every field once."""
    from flexjoint.plant import PLANT_FIELDS, PlantParams

    text = (ROOT / "docs" / "conventions.md").read_text(encoding="utf-8")
    section = text.split("Default parameters", 1)[1].split("The cascaded PD law", 1)[0]
    rows = dict(re.findall(r"^\| `(\w+)` \| ([-+0-9.eE]+) \|", section, re.M))
    assert set(rows) == set(PLANT_FIELDS)
    defaults = PlantParams()
    for name in PLANT_FIELDS:
        assert float(rows[name]) == getattr(defaults, name), name
