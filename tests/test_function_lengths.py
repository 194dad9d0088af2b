"""No function in src/ over 80 lines, but for a known list that may only shrink.

A function's length is from its ``def`` line to its last line (decorators
not counted, the signature and docstring counted: what a reader reads).
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
LIMIT = 80

#: Functions over the limit when the rule came in, with their length then.
#: Each may get shorter (lower its number), none longer; one that drops to
#: the limit or below is removed from here.
KNOWN = {
    "sayhi/cli/_benchmark.py::benchmark": 90,  # grew with the suite (issue 19)
    "sayhi/cli/_features.py::extract_cmd": 104,
    "sayhi/cli/_pipeline.py::evaluate": 92,
    "sayhi/cli/_run.py::run": 147,  # grew with --audio/--camera (issue 23)
    "sayhi/cli/_serve.py::serve": 168,
    "sayhi/features/_extractor.py::FeatureExtractor._process": 90,  # the scan phases (21)
}


def function_lengths(src: Path) -> dict[str, int]:
    """``file::Class.function`` -> its number of lines, for every function under ``src``."""
    found = {}
    for file in sorted(src.rglob("*.py")):
        todo = [(ast.parse(file.read_text(encoding="utf-8")), "")]
        while todo:
            node, prefix = todo.pop()
            for child in ast.iter_child_nodes(node):
                named = isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
                if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                    key = f"{file.relative_to(src).as_posix()}::{prefix}{child.name}"
                    found[key] = child.end_lineno - child.lineno + 1
                todo.append((child, f"{prefix}{child.name}." if named else prefix))
    return found


def too_long(lengths: dict[str, int], known: dict[str, int], limit: int = LIMIT) -> list[str]:
    """What breaks the rule: new long functions, known ones grown, known ones to remove."""
    problems = []
    for name, n in sorted(lengths.items()):
        if n > limit and name not in known:
            problems.append(f"{name}: {n} lines (over {limit}; split it)")
        elif name in known and n > known[name]:
            problems.append(f"{name}: {n} lines, was {known[name]} (known long ones only shrink)")
    for name in sorted(known):
        if lengths.get(name, 0) <= limit:
            problems.append(f"{name}: now {lengths.get(name, 'gone')}; remove it from KNOWN")
    return problems


def test_no_new_function_over_80_lines_and_the_known_ones_do_not_grow():
    assert too_long(function_lengths(SRC), KNOWN) == []


def test_the_length_check_sees_a_long_function_a_grown_one_and_a_stale_entry(tmp_path):
    body = "".join(f"    x{i} = {i}\n" for i in range(5))
    method = body.replace("    ", "        ")
    text = f"def short():\n{body}\nclass C:\n    def long(self):\n{method * 2}\ndef grown():\n{body * 2}"
    (tmp_path / "m.py").write_text(text)
    lengths = function_lengths(tmp_path)
    assert lengths == {"m.py::short": 6, "m.py::C.long": 11, "m.py::grown": 11}
    known = {"m.py::grown": 10, "m.py::short": 7, "m.py::gone": 99}
    assert too_long(lengths, known, limit=8) == [
        "m.py::C.long: 11 lines (over 8; split it)",
        "m.py::grown: 11 lines, was 10 (known long ones only shrink)",
        "m.py::gone: now gone; remove it from KNOWN",
        "m.py::short: now 6; remove it from KNOWN",
    ]
