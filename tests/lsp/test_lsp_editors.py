"""The editor files of lsp/vscode/ against the language: the TextMate grammar is the one
made from the grammar's own terminals and keywords (mis.lsp.textmate), its expressions
compile, the extension's manifest points at files that exist, and `npm ci && npm run package`
builds a .vsix of them."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import zipfile

import pytest

from lsp_support import ROOT

from mis.grammar.syntax import keywords
from mis.lsp.textmate import grammar, grammar_json

VSCODE = ROOT / "lsp" / "vscode"


def test_the_shipped_textmate_grammar_is_the_generated_one():
    shipped = (VSCODE / "syntaxes" / "mis.tmLanguage.json").read_text(encoding="utf-8")
    assert shipped == grammar_json(), (
        "run: python -m mis.lsp.textmate > lsp/vscode/syntaxes/mis.tmLanguage.json"
    )


def _expressions(node):
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ("match", "begin", "end"):
                yield value
            else:
                yield from _expressions(value)
    elif isinstance(node, list):
        for x in node:
            yield from _expressions(x)


def test_the_grammar_names_every_item_keyword_and_its_expressions_compile():
    g = grammar()
    items = " ".join(p["match"] for p in g["repository"]["item"]["patterns"])
    for word in [*keywords("DECL_KIND"), *keywords("EVENT_KIND"), "measure"]:
        assert re.search(rf"\b{word}\b", items), word
    for expression in _expressions(g):
        re.compile(expression)


def test_the_extension_manifest_points_at_its_files():
    manifest = json.loads((VSCODE / "package.json").read_text(encoding="utf-8"))
    (language,) = manifest["contributes"]["languages"]
    assert language["id"] == "mis" and language["extensions"] == [".mis"]
    assert (VSCODE / language["configuration"]).is_file()
    (tm,) = manifest["contributes"]["grammars"]
    assert (VSCODE / tm["path"]).is_file() and tm["scopeName"] == grammar()["scopeName"]
    assert (VSCODE / "src" / "extension.ts").is_file() and (VSCODE / "package-lock.json").is_file()
    assert {"mis.path", "mis.python"} <= set(manifest["contributes"]["configuration"]["properties"])
    assert "package" in manifest["scripts"]
    config = json.loads((VSCODE / "language-configuration.json").read_text(encoding="utf-8"))
    assert config["comments"]["lineComment"] == "#"


@pytest.mark.slow
def test_npm_ci_and_npm_run_package_build_a_vsix_with_the_client_and_the_grammar(tmp_path):
    """The documented build (lsp/vscode/README.md), in a copy of the folder: the .vsix holds the
    compiled client that starts `mis lsp`, the manifest's entry point, and the shipped grammar."""
    npm = shutil.which("npm")
    if npm is None or shutil.which("node") is None:
        pytest.skip("npm/node is not installed: the VS Code extension cannot be built")
    folder = tmp_path / "vscode"
    shutil.copytree(VSCODE, folder, ignore=shutil.ignore_patterns("node_modules", "out", "*.vsix"))
    for step in (["ci", "--no-audit", "--no-fund"], ["run", "package"]):
        r = subprocess.run([npm, *step], cwd=folder, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"npm {' '.join(step)} failed:\n{r.stdout}\n{r.stderr}"
    manifest = json.loads((VSCODE / "package.json").read_text(encoding="utf-8"))
    with zipfile.ZipFile(folder / "mis-language.vsix") as vsix:
        names = set(vsix.namelist())
        main = "extension/" + manifest["main"].removeprefix("./")
        main = main if main.endswith(".js") else main + ".js"
        assert main in names and "extension/package.json" in names
        client = vsix.read(main).decode("utf-8")
        assert '"lsp"' in client and "mis.interpreter.cli" in client and "vscode-languageclient" in client
        grammar_file = "extension/" + manifest["contributes"]["grammars"][0]["path"].removeprefix("./")
        assert vsix.read(grammar_file).decode("utf-8") == grammar_json()
        assert any(n.startswith("extension/node_modules/vscode-languageclient/") for n in names)
