"""Habits the repository keeps, checked on its own source files.

Each is a rule a newcomer could break without noticing: the command modules form no import cycle with
``benchctl.cli``; analysis uses the simulator's physics through public names only; the bench side does not
import the analysis side; every command exits
with :class:`benchctl.exitcodes.ExitCode`; nothing points to a file outside the repository; no handler
swallows every exception silently; the packages' examples run as doctests; every public function documents
its parameters in numpydoc form.
"""

from __future__ import annotations

import ast
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tracked(*patterns: str) -> list[Path]:
    try:
        out = subprocess.run(
            ["git", "ls-files", *patterns], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / p for p in out.split()]


def test_command_modules_do_not_import_the_cli_module():
    """``benchctl.cli`` imports the command modules to register them; they import what they share
    from :mod:`benchctl.commands.common`, never from ``cli`` (no cycle)."""
    bad = [
        p.name
        for p in (ROOT / "benchctl" / "commands").glob("*.py")
        if re.search(
            r"^\s*(from benchctl\.cli import|from benchctl import cli|import benchctl\.cli)", p.read_text(), re.M
        )
    ]
    assert bad == []


def test_analysis_uses_only_public_names_of_the_simulator():
    """The analysis packages read the simulator's physics through its public names (no ``_name`` of
    ``benchctl.sim``), so the simulator's internals can change without breaking calibration."""
    imp = re.compile(r"^\s*from benchctl\.sim[\w.]* import \(?([^)\n]*)", re.M)
    attr = re.compile(r"\b_m\._[a-z]\w*")
    bad = []
    for p in _tracked("analysis/*.py", "benchctl/control/*.py"):
        text = p.read_text()
        for m in imp.finditer(text):
            names = [x.split(" as ")[0].strip() for x in m.group(1).split(",")]
            bad += [f"{p.relative_to(ROOT)}: {n}" for n in names if n.startswith("_")]
        bad += [f"{p.relative_to(ROOT)}: {m.group(0)}" for m in attr.finditer(text)]
    assert bad == []


def test_the_bench_side_does_not_import_the_analysis_side():
    """Data flow one way: protocol → plan → backend → recorder → analysis. Outside the commands (which
    run the analysis after a run), nothing of :mod:`benchctl` imports :mod:`analysis`; the identified
    models a controller is designed from are :mod:`benchctl.models`."""
    imp = re.compile(r"^\s*(from analysis[\w.]* import|import analysis)", re.M)
    bad = [
        str(p.relative_to(ROOT))
        for p in _tracked("benchctl/*.py")
        if "commands" not in p.parts and p.name != "cli.py" and imp.search(p.read_text())
    ]
    assert bad == []


def test_every_command_exits_with_an_exit_code_member():
    bad = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in _tracked("benchctl/*.py")
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if re.search(r"typer\.Exit\(\s*(code\s*=\s*)?\d", line)
    ]
    assert bad == []


def test_nothing_points_outside_the_repository():
    """A clone is all a reader has: no path into a sibling folder of the repository."""
    pat = re.compile(r"\.\./shared\b|\.\./seed\b|\.\./design\b")
    bad = [
        str(p.relative_to(ROOT))
        for p in _tracked("*.py", "*.md", "*.yaml", "*.toml", "*.st")
        if p.is_file() and pat.search(p.read_text(errors="replace"))
    ]
    assert bad == []


def test_no_handler_swallows_every_exception_silently():
    """``except Exception: pass`` hides bugs: a handler that catches everything must say what it caught."""
    bad = []
    for p in _tracked("benchctl/*.py", "analysis/*.py", "independent/*.py", "benchmarks/*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            if not isinstance(node, ast.ExceptHandler):
                continue
            broad = node.type is None or (
                isinstance(node.type, ast.Name) and node.type.id in ("Exception", "BaseException")
            )
            silent = all(
                isinstance(b, ast.Pass) or (isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant))
                for b in node.body
            )
            if broad and silent:
                bad.append(f"{p.relative_to(ROOT)}:{node.lineno}")
    assert bad == []


def test_the_packages_examples_run_as_doctests():
    text = (ROOT / "pyproject.toml").read_text()  # tomllib is 3.11+, the package supports 3.10
    addopts = re.search(r'^addopts\s*=\s*"([^"]*)"', text, re.M)
    testpaths = re.search(r"^testpaths\s*=\s*\[([^\]]*)\]", text, re.M)
    assert addopts and "--doctest-modules" in addopts.group(1).split()
    assert testpaths and {"benchctl", "analysis", "independent"} <= set(re.findall(r'"([^"]+)"', testpaths.group(1)))


def _is_cli_command(fn: ast.FunctionDef) -> bool:
    """A typer command (``@app.command(...)``): its docstring is the command's ``--help`` text."""
    return any(
        isinstance(d, ast.Call) and isinstance(d.func, ast.Attribute) and d.func.attr == "command"
        for d in fn.decorator_list
    )


def test_every_public_function_documents_its_parameters():
    """numpydoc ``Parameters`` on each public function and method of ``benchctl`` and ``analysis`` that
    takes any (the typer commands excepted: their options carry their own help)."""
    bad = []
    for p in _tracked("benchctl/*.py", "analysis/*.py"):

        def walk(body, public=True):
            for n in body:
                if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and public and not n.name.startswith("_"):
                    args = [a.arg for a in n.args.args + n.args.kwonlyargs if a.arg not in ("self", "cls")]
                    doc = ast.get_docstring(n) or ""
                    if args and not _is_cli_command(n) and "Parameters\n" not in doc:
                        bad.append(f"{p.relative_to(ROOT)}:{n.lineno} {n.name}")
                elif isinstance(n, ast.ClassDef):
                    walk(n.body, public and not n.name.startswith("_"))

        walk(ast.parse(p.read_text()).body)
    assert bad == []
