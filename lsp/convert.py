"""The core's plain data in LSP types (lsprotocol): diagnostics, ranges, completion items,
symbols, folding ranges, semantic tokens, edits."""

from __future__ import annotations

from lsprotocol import types as lsp

from mis.grammar.diagnostics import Diagnostic, Span
from mis.lsp.complete import Completion
from mis.lsp.outline import TOKEN_MODIFIERS, TOKEN_TYPES, Fold, Outline, SemanticToken
from mis.lsp.positions import LineIndex

SEVERITY = {
    "error": lsp.DiagnosticSeverity.Error,
    "warning": lsp.DiagnosticSeverity.Warning,
    "info": lsp.DiagnosticSeverity.Information,
}

COMPLETION_KIND = {
    "keyword": lsp.CompletionItemKind.Keyword,
    "key": lsp.CompletionItemKind.Property,
    "plugin": lsp.CompletionItemKind.Module,
    "value": lsp.CompletionItemKind.EnumMember,
    "unit": lsp.CompletionItemKind.Unit,
    "reference": lsp.CompletionItemKind.Reference,
    "event": lsp.CompletionItemKind.Event,
    "body": lsp.CompletionItemKind.Constant,
    "function": lsp.CompletionItemKind.Function,
}

SYMBOL_KIND = {
    "mission": lsp.SymbolKind.Module,
    "spacecraft": lsp.SymbolKind.Class,
    "world": lsp.SymbolKind.Namespace,
    "station": lsp.SymbolKind.Object,
    "sensor": lsp.SymbolKind.Object,
    "star": lsp.SymbolKind.Constant,
    "body": lsp.SymbolKind.Constant,
    "montecarlo": lsp.SymbolKind.Struct,
    "output": lsp.SymbolKind.Struct,
    "measure": lsp.SymbolKind.Array,
    "statement": lsp.SymbolKind.Property,
}


def position(p) -> lsp.Position:
    return lsp.Position(line=p.line, character=p.character)


def range_(lines: LineIndex, span: Span | None) -> lsp.Range:
    start, end = lines.range(span)
    return lsp.Range(start=position(start), end=position(end))


def diagnostic(d: Diagnostic, lines: LineIndex) -> lsp.Diagnostic:
    """A core diagnostic as LSP shows it: the message of `mis check`, its hints on lines of
    their own, the same span in the client's position encoding."""
    message = "\n".join([d.message, *(f"hint: {h}" for h in d.hints)])
    return lsp.Diagnostic(
        range=range_(lines, d.span), message=message, severity=SEVERITY[d.severity], code=d.code, source="mis"
    )


def completion(c: Completion, lines: LineIndex, markdown: bool) -> lsp.CompletionItem:
    text = c.insert_text if c.insert_text is not None else c.label
    edit = None
    if c.replace is not None:
        start, end = lines.position_of_offset(c.replace[0]), lines.position_of_offset(c.replace[1])
        edit = lsp.TextEdit(range=lsp.Range(start=position(start), end=position(end)), new_text=text)
    doc: str | lsp.MarkupContent | None = None
    if c.documentation:
        doc = (
            lsp.MarkupContent(kind=lsp.MarkupKind.Markdown, value=c.documentation)
            if markdown
            else c.documentation
        )
    return lsp.CompletionItem(
        label=c.label,
        kind=COMPLETION_KIND.get(c.kind),
        detail=c.detail or None,
        documentation=doc,
        sort_text=c.sort or None,
        filter_text=c.label,
        text_edit=edit,
        insert_text=None if edit else text,
    )


def symbol(o: Outline, lines: LineIndex) -> lsp.DocumentSymbol:
    kind = SYMBOL_KIND.get(o.kind, lsp.SymbolKind.Event)
    if o.kind == "statement" and o.children:
        kind = lsp.SymbolKind.Object
    return lsp.DocumentSymbol(
        name=o.name,
        detail=o.detail or None,
        kind=kind,
        range=range_(lines, o.span),
        selection_range=range_(lines, o.selection),
        children=[symbol(c, lines) for c in o.children] or None,
    )


def folding(f: Fold, lines: LineIndex) -> lsp.FoldingRange:
    """A fold of core lines as LSP lines (which also end at a lone '\\r')."""
    kind = lsp.FoldingRangeKind.Comment if f.kind == "comment" else lsp.FoldingRangeKind.Region
    return lsp.FoldingRange(start_line=lines.position(f.start_line, 1).line,
                            end_line=lines.position(f.end_line, 1).line, kind=kind)


LEGEND = lsp.SemanticTokensLegend(token_types=list(TOKEN_TYPES), token_modifiers=list(TOKEN_MODIFIERS))


def semantic_tokens(tokens: list[SemanticToken], lines: LineIndex) -> lsp.SemanticTokens:
    """The LSP encoding: per token (line delta, start delta, length, type, modifier bits)."""
    data: list[int] = []
    prev_line, prev_start = 0, 0
    for t in sorted(tokens, key=lambda t: (t.span.line, t.span.column)):
        start, end = lines.range(t.span)
        length = end.character - start.character
        if length <= 0 or start.line != end.line:
            continue
        delta_line = start.line - prev_line
        delta_start = start.character - prev_start if delta_line == 0 else start.character
        bits = 0
        for m in t.modifiers:
            bits |= 1 << TOKEN_MODIFIERS.index(m)
        data.extend([delta_line, delta_start, length, TOKEN_TYPES.index(t.type), bits])
        prev_line, prev_start = start.line, start.character
    return lsp.SemanticTokens(data=data)


def edit(span: Span, text: str, lines: LineIndex) -> lsp.TextEdit:
    return lsp.TextEdit(range=range_(lines, span), new_text=text)
