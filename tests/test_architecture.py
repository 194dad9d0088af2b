"""The house's rules (docs/ARCHITECTURE.md): layers, private modules, a light ``--help``.

Each checker is also run on a small package written to ``tmp_path`` that
breaks the rule, so a checker that stopped seeing anything would fail here.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


def _module_name(file: Path, src: Path) -> str:
    parts = file.relative_to(src).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported_names(tree: ast.AST, module: str, is_package: bool):
    """(line, dotted name) of everything a module imports, relative imports resolved."""
    here = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from ((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = here.split(".")[: len(here.split(".")) - node.level + 1]
                base = ".".join([*parent, *([node.module] if node.module else [])])
            yield from ((node.lineno, f"{base}.{a.name}") for a in node.names)


def private_imports(src: Path, root: str) -> list[str]:
    """Imports of another package's private module or name, as ``file:line: a -> b``.

    A package is ``root.<name>``; inside it anything goes. ``root._x`` (the
    root's own private modules, e.g. ``sayhi._lazy``) is for every package.
    """
    found = []
    for file in sorted((src / root).rglob("*.py")):
        module = _module_name(file, src)
        tree = ast.parse(file.read_text(encoding="utf-8"))
        for line, name in _imported_names(tree, module, file.name == "__init__.py"):
            parts = name.split(".")
            if parts[0] != root or parts[:2] == module.split(".")[:2]:
                continue
            if any(p.startswith("_") and not p.startswith("__") for p in parts[2:]):
                found.append(f"{file.relative_to(src)}:{line}: {module} -> {name}")
    return found


def _write_package(tmp_path: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text), encoding="utf-8")
    return tmp_path


def test_no_package_imports_another_packages_private_modules():
    assert private_imports(SRC, "sayhi") == []


def test_the_private_import_check_sees_a_private_import(tmp_path):
    src = _write_package(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/_shared.py": "",
        "pkg/a/__init__.py": "from pkg.a._inner import thing\n",
        "pkg/a/_inner.py": "thing = 1\ndef _helper(): ...\n",
        "pkg/b/__init__.py": "from pkg import _shared\nfrom pkg.a import thing\n",
        "pkg/b/user.py": "from pkg.a._inner import thing\nfrom ..a._inner import _helper\n"
        "from pkg.a import _helper\n",
    })  # fmt: skip
    found = private_imports(src, "pkg")
    assert found == [
        "pkg/b/user.py:1: pkg.b.user -> pkg.a._inner.thing",
        "pkg/b/user.py:2: pkg.b.user -> pkg.a._inner._helper",
        "pkg/b/user.py:3: pkg.b.user -> pkg.a._helper",
    ]


def _lint_imports(config: Path, path: Path) -> subprocess.CompletedProcess:
    code = (
        "import sys; from importlinter.cli import lint_imports; "
        f"sys.exit(lint_imports(config_filename={str(config)!r}, no_cache=True, no_logo=True))"
    )
    return subprocess.run([sys.executable, "-c", code], cwd=path, capture_output=True,
                          text=True, env={"PYTHONPATH": str(path), "PATH": ""}, timeout=120)  # fmt: skip


def test_the_layer_contract_in_pyproject_is_kept():
    done = _lint_imports(ROOT / "pyproject.toml", SRC)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "1 kept, 0 broken" in done.stdout


def test_the_layer_contract_catches_an_upward_import(tmp_path):
    src = _write_package(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/low/__init__.py": "from pkg.high import x\n",
        "pkg/high/__init__.py": "x = 1\n",
    })  # fmt: skip
    (tmp_path / "contract.toml").write_text(textwrap.dedent("""\
        [tool.importlinter]
        root_package = "pkg"
        [[tool.importlinter.contracts]]
        name = "layers"
        type = "layers"
        layers = ["pkg.high", "pkg.low"]
        """))  # fmt: skip
    done = _lint_imports(tmp_path / "contract.toml", src)
    assert done.returncode == 1
    assert "pkg.low -> pkg.high" in done.stdout


HEAVY = ("pandas", "pyarrow", "torch", "darts", "sklearn", "mediapipe", "cv2", "fastapi")


def _modules_after(args: list[str]) -> dict:
    code = (
        "import json, sys\n"
        "from sayhi.cli import main\n"
        f"status = main({args!r})\n"
        f"print(json.dumps({{'status': status, 'loaded': [m for m in {HEAVY!r} if m in sys.modules]}}))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={"PYTHONPATH": str(SRC), "PATH": "", "COLUMNS": "100"},
                          timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("args", [["--help"], ["run", "--help"], ["simulate", "--help"]])
def test_help_loads_no_heavy_library(args):
    found = _modules_after(args)
    assert found == {"status": 0, "loaded": []}


def test_the_heavy_library_check_sees_pandas_when_a_command_loads_it(tmp_path):
    found = _modules_after(["simulate", "--n", "3", "--n-test", "2", "--out", str(tmp_path / "d")])
    assert found["status"] == 0
    assert "pandas" in found["loaded"]
