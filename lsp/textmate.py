"""The TextMate grammar of .mis for editors (lsp/vscode/syntaxes/mis.tmLanguage.json), made
from the language's own definitions: the item keywords and the NUMBER, UNIT, DATETIME and
TIMESCALE terminals of grammar/mis.lark, the geometric events, the body names.

    python -m mis.lsp.textmate > lsp/vscode/syntaxes/mis.tmLanguage.json

(tests/lsp checks that the shipped file is what this makes). It highlights before the server
has answered; the server's semantic tokens then refine it.
"""

from __future__ import annotations

import json
import re
from typing import Any

from mis.grammar import syntax
from mis.interpreter.frontend.model.types import GEOMETRIC_EVENTS
from mis.stdlib.bodies import BODY_NAMES


def _terminal(name: str) -> str:
    """A terminal's regular expression, its groups made non-capturing (the grammar numbers its own)."""
    for term in syntax.parser().terminals:
        if term.name == name:
            return re.sub(r"(?<!\\)\((?!\?)", "(?:", term.pattern.value)
    raise KeyError(name)


def _words(words: list[str] | tuple[str, ...]) -> str:
    return "|".join(sorted(words, key=lambda w: (-len(w), w)))


# The scopes a value may hold, in the order TextMate tries them (first match wins).
VALUES = (
    "string",
    "epoch",
    "keyword",
    "constant",
    "call",
    "quantity",
    "vector-unit",
    "body",
    "operator",
    "punctuation",
)


def grammar() -> dict[str, Any]:
    values = [{"include": f"#{name}"} for name in VALUES]
    return {
        "$schema": "https://raw.githubusercontent.com/martinring/tmlanguage/master/tmlanguage.json",
        "name": "mis",
        "scopeName": "source.mis",
        "fileTypes": ["mis"],
        "patterns": [{"include": "#comment"}, {"include": "#item"}, {"include": "#block"}, *values],
        "repository": {**_structure(values), **_values()},
    }


def _structure(values: list[dict[str, str]]) -> dict[str, Any]:
    """Comments, strings, the item keywords that open a line, blocks and their statement keys."""
    decl = _words(syntax.keywords("DECL_KIND"))
    event = _words(syntax.keywords("EVENT_KIND"))
    return {
        "comment": {"name": "comment.line.number-sign.mis", "match": "#.*$"},
        "string": {
            "name": "string.quoted.double.mis",
            "begin": '"',
            "end": '"|$',
            "patterns": [{"name": "constant.character.escape.mis", "match": "\\\\."}],
        },
        "item": {
            "patterns": [
                {
                    "match": f"(?:^|(?<=;))\\s*\\b({decl})\\b",
                    "captures": {"1": {"name": "storage.type.mis"}},
                },
                {
                    "match": f"(?:^|(?<=;))\\s*\\b({event})\\b",
                    "captures": {"1": {"name": "keyword.control.event.mis"}},
                },
                {
                    "match": "(?:^|(?<=;))\\s*\\b(measure)\\b",
                    "captures": {"1": {"name": "keyword.control.schedule.mis"}},
                },
            ]
        },
        "block": {
            "begin": "\\{",
            "end": "\\}",
            "beginCaptures": {"0": {"name": "punctuation.section.block.begin.mis"}},
            "endCaptures": {"0": {"name": "punctuation.section.block.end.mis"}},
            "patterns": [{"include": "#comment"}, {"include": "#key"}, {"include": "#block"}, *values],
        },
        "key": {
            "match": "(?:^|(?<=[{;]))\\s*([A-Za-z_][A-Za-z0-9_]*)",
            "captures": {"1": {"name": "variable.other.property.mis"}},
        },
    }


def _values() -> dict[str, Any]:
    """The scopes of VALUES but the string: epochs, words, numbers with units, bodies, operators."""
    unit = _terminal("UNIT")
    return {
        "epoch": {
            "match": f"({_terminal('DATETIME')})(?:\\s+({_terminal('TIMESCALE')}))?",
            "captures": {
                "1": {"name": "constant.numeric.datetime.mis"},
                "2": {"name": "support.constant.timescale.mis"},
            },
        },
        "keyword": {"name": "keyword.other.mis", "match": "\\b(at|after|from|to|until|every|over|when)\\b"},
        "constant": {
            "patterns": [
                {"name": "constant.language.t0.mis", "match": "\\bT0\\b"},
                {"name": "constant.language.boolean.mis", "match": "\\b(true|false)\\b"},
            ]
        },
        "call": {
            "match": f"\\b({_words([*GEOMETRIC_EVENTS, 'diag', 'table'])})(?=\\s*\\()",
            "captures": {"1": {"name": "support.function.mis"}},
        },
        "quantity": {
            "match": f"(?<![\\w.])({_terminal('NUMBER')})(?:\\s*({unit}))?",
            "captures": {"1": {"name": "constant.numeric.mis"}, "2": {"name": "keyword.other.unit.mis"}},
        },
        "vector-unit": {
            "match": f"(?<=\\])\\s*({unit})",
            "captures": {"1": {"name": "keyword.other.unit.mis"}},
        },
        "body": {"name": "support.constant.body.mis", "match": f"\\b({_words(BODY_NAMES)})\\b"},
        "operator": {"name": "keyword.operator.mis", "match": "->|<=|>=|==|!=|[<>+\\-]"},
        "punctuation": {
            "patterns": [
                {"name": "punctuation.separator.mis", "match": "[,;]"},
                {"name": "punctuation.bracket.mis", "match": "[\\[\\]()]"},
            ]
        },
    }


def grammar_json() -> str:
    return json.dumps(grammar(), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    print(grammar_json(), end="")
