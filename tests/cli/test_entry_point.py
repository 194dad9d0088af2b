"""The real entry points as a newcomer meets them: usage mistakes are one line, never a traceback.

Every case runs the installed ``sayhi`` script (beside ``sys.executable``)
and ``python -m sayhi`` as subprocesses, so what is tested is what a user
runs (the console-script wrapper, ``main``, typer and the click it carries).
The subprocesses run in a thread pool, all of them once per module.
"""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import typer.main

from sayhi.cli import app

BIN = Path(sys.executable).parent
ENTRY_POINTS = {"script": [str(BIN / "sayhi")], "module": [sys.executable, "-m", "sayhi"]}


def _command_paths(command, path=()):
    yield path
    for name, sub in sorted(getattr(command, "commands", {}).items()):
        yield from _command_paths(sub, (*path, name))


#: Every command and subcommand of the app: a new command is covered by itself.
COMMANDS = list(_command_paths(typer.main.get_command(app)))

#: (arguments, the error line's text) of usage mistakes.
MISTAKES = {
    "no such command": (["foo"], "Error: No such command 'foo'."),
    "typo of a command": (["trian"], "Did you mean 'train'?"),
    "no such option": (["train", "--bogus"], "Error: No such option: --bogus"),
    "bad value": (["simulate", "--n", "abc"], "Error: Invalid value for '--n'"),
    "missing argument": (["evaluate"], "Error: Missing argument 'model'."),
    "missing subcommand argument": (["dataset", "stats"], "Error: Missing argument"),
}

CASES = [(ep, tuple(args)) for ep in ENTRY_POINTS for args, _ in MISTAKES.values()]
CASES += [(ep, args) for ep in ENTRY_POINTS for args in [(), ("--version",), ("--help",)]]
CASES += [("script", (*path, "--help")) for path in COMMANDS if path]


@pytest.fixture(scope="module")
def runs():
    env = {**os.environ, "COLUMNS": "100", "NO_COLOR": "1"}

    def run(case):
        ep, args = case
        return subprocess.run([*ENTRY_POINTS[ep], *args], capture_output=True, text=True,
                              env=env, timeout=120)  # fmt: skip

    with ThreadPoolExecutor(max_workers=4) as pool:
        return dict(zip(CASES, pool.map(run, CASES), strict=True))


def _no_traceback(proc):
    assert "Traceback" not in proc.stdout + proc.stderr


@pytest.mark.parametrize("entry", ENTRY_POINTS)
@pytest.mark.parametrize("mistake", MISTAKES)
def test_usage_mistake_is_usage_hint_and_one_error_line(runs, entry, mistake):
    args, text = MISTAKES[mistake]
    proc = runs[entry, tuple(args)]
    _no_traceback(proc)
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("Error: ")]
    assert len(errors) == 1 and text in errors[0], proc.stderr
    usage = " ".join(["sayhi", *args[:1]]) if args[0] in _top_commands() else "sayhi"
    assert lines[0].startswith(f"Usage: {usage} "), proc.stderr
    assert lines[1].startswith("Try '") and "--help' for help." in lines[1]
    assert len(lines) == 3  # usage, hint, error: nothing else


def _top_commands() -> set[str]:
    return {path[0] for path in COMMANDS if len(path) == 1}


@pytest.mark.parametrize("entry", ENTRY_POINTS)
def test_no_arguments_prints_the_help(runs, entry):
    proc = runs[entry, ()]
    _no_traceback(proc)
    assert proc.returncode == 0 and proc.stderr == ""
    assert "Usage: sayhi [OPTIONS] COMMAND" in proc.stdout
    for name in _top_commands():
        assert name in proc.stdout
    assert proc.stdout.rstrip() == runs[entry, ("--help",)].stdout.rstrip()


@pytest.mark.parametrize("entry", ENTRY_POINTS)
def test_version_lists_sayhi_and_main_libraries_in_one_line(runs, entry):
    import importlib.metadata as md

    proc = runs[entry, ("--version",)]
    _no_traceback(proc)
    assert proc.returncode == 0 and proc.stderr == ""
    assert proc.stdout.count("\n") == 1
    line = proc.stdout.strip()
    assert line.startswith(f"sayhi {md.version('sayhi')} (")
    for dist in ("mediapipe", "darts", "scikit-learn", "torch"):
        assert f"{dist} {md.version(dist)}" in line


@pytest.mark.parametrize("path", [p for p in COMMANDS if p], ids=" ".join)
def test_every_command_has_help(runs, path):
    proc = runs["script", (*path, "--help")]
    _no_traceback(proc)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert f"Usage: sayhi {' '.join(path)}" in proc.stdout


def test_version_does_not_import_heavy_libraries():
    code = ("import sys; from sayhi.cli import main; main(['--version']); "
            "print(sorted(m for m in ('torch', 'darts', 'sklearn', 'mediapipe') if m in sys.modules))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


#: What ``sayhi --help`` must not pay for: each costs 0.1 s to seconds to import.
HEAVY = ("torch", "darts", "sklearn", "mediapipe", "fastapi")


@pytest.mark.parametrize("argv", [None, ["--help"], ["train", "--help"]], ids=str)
def test_cli_import_and_help_load_no_heavy_library(argv):
    """The option defaults are read at import from light options modules (issue: 1.6 s --help)."""
    run = "" if argv is None else f"main({argv!r}); "
    code = (f"import sys; from sayhi.cli import main; {run}"
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout[-500:]


def test_packaging_metadata_builds_without_warnings(tmp_path):
    """What ``pip install -e .`` runs first, with every warning an error (setuptools' own)."""
    root = Path(__file__).resolve().parents[2]
    code = ("import setuptools.build_meta as b, sys; "
            "b.prepare_metadata_for_build_editable(sys.argv[1])")  # fmt: skip
    proc = subprocess.run([sys.executable, "-W", "error", "-c", code, str(tmp_path)], cwd=root,
                          capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Warning" not in proc.stderr
    meta = next(tmp_path.glob("*.dist-info")) / "METADATA"
    assert "License-Expression: MIT" in meta.read_text()
