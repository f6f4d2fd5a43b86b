"""The layout rules of docs/architecture.md and STYLE.md, read from the source with `ast`: a
function fits on a screen (80 lines) in grammar/, interpreter/ and lsp/; grammar/ imports nothing
of the model, the interpreter or the editor; stdlib/ is the numeric core (no lark, pydantic or
any other mis package); the top level of interpreter/ holds only its stages and the CLI."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_FUNCTION_LINES = 80


def _sources(folder: str) -> list[Path]:
    return sorted((ROOT / folder).rglob("*.py"))


def _module(path: Path) -> str:
    """The dotted name `path` is imported as (the top-level folders are subpackages of mis)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(["mis", *parts])


def _imports(path: Path) -> set[str]:
    package = _module(path) if path.name == "__init__.py" else _module(path).rpartition(".")[0]
    return _imports_in(path.read_text(), package, str(path))


def _imports_in(source: str, package: str, filename: str = "<source>") -> set[str]:
    """Every module `source` (a module of `package`) imports, relative imports resolved, at any
    depth (a lazy import inside a function counts too)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            parts = package.split(".")
            base = parts[: len(parts) - node.level + 1] if node.level else []
            stem = ".".join([*base, node.module] if node.module else base)
            found.add(stem)
            # `from mis import interpreter` imports the subpackage
            found.update(f"{stem}.{alias.name}" for alias in node.names)
    return found


def _under(name: str, packages: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in packages)


def _offending_imports(folder: str, forbidden: tuple[str, ...]) -> list[str]:
    return [
        f"{path.relative_to(ROOT)}: {name}"
        for path in _sources(folder)
        for name in sorted(_imports(path))
        if _under(name, forbidden)
    ]


@pytest.mark.parametrize("folder", ["grammar", "interpreter", "lsp"])
def test_no_function_is_longer_than_a_screen(folder):
    long = [
        f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)"
        for path in _sources(folder)
        for node in ast.walk(ast.parse(path.read_text(), str(path)))
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert long == []


def test_grammar_imports_nothing_of_the_model_the_interpreter_or_the_editor():
    assert _offending_imports("grammar", ("mis.interpreter", "mis.stdlib", "mis.lsp")) == []


def test_stdlib_imports_no_parser_no_pydantic_and_no_other_mis_package():
    forbidden = ("lark", "pydantic", "mis.interpreter", "mis.grammar", "mis.lsp")
    assert _offending_imports("stdlib", forbidden) == []


def test_the_top_level_of_interpreter_holds_only_its_stages_and_the_cli():
    top = ROOT / "interpreter"
    strays = [
        p.name
        for p in top.iterdir()
        if p.name != "__pycache__"
        and not (p.is_dir() and (p / "__init__.py").is_file())
        and p.name not in ("__init__.py", "cli.py")
    ]
    assert strays == []


def test_the_import_walk_sees_relative_and_lazy_imports():
    """The rules above are only as good as `_imports_in`: it must resolve `from ..x import y`
    and see an import inside a function."""
    source = "def f():\n    from ..interpreter import cli\n    import lark\n"
    assert {"mis.interpreter", "mis.interpreter.cli", "lark"} <= _imports_in(source, "mis.stdlib")
