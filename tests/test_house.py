"""The house rules that a grep can check: the library speaks its own language, not the CLI's, and its
imports run downwards (README "Layout"), at the top of each module where a reader sees them."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from mavplan.cli.options import cli_flag
from mavplan.common.errors import UsageError

PACKAGE = Path(__file__).resolve().parents[1] / "mavplan"
FLAG_IN_TEXT = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")


def _texts(tree: ast.AST):
    """(line, text) of every string literal that is not a docstring (f-strings: their literal parts)."""
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                docstrings.add(id(first.value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
            yield node.lineno, node.value


def test_no_cli_flag_in_a_library_message():
    """Outside cli/, no message names a command-line option: a Python caller passed parameters, not
    flags.  The library names the parameter and lists it in the error's ``terms``; the CLI names the flag.
    (An argv token on its own, like the stub's command line in jobs/demo.py, is not a message.)"""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if "cli" in path.relative_to(PACKAGE).parts[:1]:
            continue
        for line, text in _texts(ast.parse(path.read_text(), str(path))):
            if FLAG_IN_TEXT.fullmatch(text):
                continue  # an argument of a command line
            if FLAG_IN_TEXT.search(text):
                found.append(f"{path.relative_to(PACKAGE)}:{line}: {text!r}")
    assert found == []


@pytest.mark.parametrize("message, terms, cli", [
    ("runs must be 1..10, got 0", ("runs",), "--runs must be 1..10, got 0"),
    ("workers is for the local cluster; with scheduler the cluster's workers are used", ("workers", "scheduler"),
     "--workers is for the local cluster; with --scheduler the cluster's workers are used"),
    ("heartbeat_timeout_s must be > 0", ("heartbeat_timeout_s",), "--heartbeat-timeout-s must be > 0"),
    ("a runs_total of 3", ("runs",), "a runs_total of 3"),  # a whole word only
])
def test_the_cli_names_the_terms_of_an_error_as_its_options(message, terms, cli):
    assert UsageError(message, terms=terms).in_terms(cli_flag) == cli
    assert str(UsageError(message, terms=terms)) == message


# README "Layout": each stage and the stages below it, which it may import (nothing upward, nothing in a
# circle); "(top)" is mavplan's own top-level modules (the console entry point, the version)
BELOW = {
    "common": (),
    "scenario": ("common",),
    "mission": ("common", "scenario"),
    "model": ("common", "scenario", "mission"),
    "formats": ("common", "scenario", "mission"),
    "link": ("common", "scenario", "mission"),
    "planners": ("common", "scenario", "mission", "model"),
    "sim": ("common", "scenario", "mission", "model"),
    "jobs": ("common", "scenario", "mission", "model", "formats", "link", "planners", "sim"),
    "cli": ("common", "scenario", "mission", "model", "formats", "link", "planners", "sim", "jobs", "(top)"),
    "(top)": ("cli",),
}
# where an import inside a function is the point: the console entry point installs its Ctrl-C handler
# before anything heavy loads (mavplan/_console.py), and the thin CLI loads a command's work when it runs
HIDDEN_IMPORTS_ALLOWED = ("cli", "(top)")


def _stage(parts: tuple[str, ...]) -> str:
    """The stage of a module given by its parts below mavplan/ (a folder's name, or "(top)")."""
    return parts[0] if len(parts) > 1 or (parts and (PACKAGE / parts[0]).is_dir()) else "(top)"


def _project_imports(path: Path):
    """(line, imported module's parts below mavplan/, inside a function) of each import of mavplan in `path`."""
    rel = path.relative_to(PACKAGE)
    here = rel.parts[:-1]  # the package a relative import starts from
    tree = ast.parse(path.read_text(), str(path))
    in_function = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            in_function.update(id(sub) for sub in ast.walk(node) if sub is not node)
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + 1]
                module = tuple((node.module or "").split(".")) if node.module else ()
                targets = [base + module] if node.module else [base + (a.name,) for a in node.names]
            elif (node.module or "").split(".")[0] in ("mavplan", "sitl_stub"):
                targets = [tuple(node.module.split("."))[1:] if node.module.startswith("mavplan") else ("sitl_stub",)]
        elif isinstance(node, ast.Import):
            targets = [tuple(a.name.split("."))[1:] for a in node.names if a.name.split(".")[0] == "mavplan"]
            targets += [("sitl_stub",) for a in node.names if a.name.split(".")[0] == "sitl_stub"]
        for target in targets:
            yield node.lineno, target, id(node) in in_function


def test_imports_run_downwards():
    """Every import of a mavplan module, at a module's top or inside a function, is of its own stage or of
    one below it (README "Layout"); mavplan never imports the SITL stub (the stub imports mavplan)."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        stage = _stage(path.relative_to(PACKAGE).parts)
        for line, target, _ in _project_imports(path):
            if target == ("sitl_stub",):
                found.append(f"{path.relative_to(PACKAGE)}:{line}: imports sitl_stub")
                continue
            to = _stage(target)
            if to != stage and to not in BELOW[stage]:
                found.append(f"{path.relative_to(PACKAGE)}:{line}: {stage} imports {'.'.join(target)} ({to})")
    assert found == []


def test_no_hidden_project_import():
    """Outside the CLI and the console entry point, a module's project imports are at its top, where the
    layering shows: none inside a function."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if _stage(path.relative_to(PACKAGE).parts) in HIDDEN_IMPORTS_ALLOWED:
            continue
        found += [f"{path.relative_to(PACKAGE)}:{line}: {'.'.join(target)}"
                  for line, target, hidden in _project_imports(path) if hidden]
    assert found == []
