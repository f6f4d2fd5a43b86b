"""`body Moon { gravity "FILE" degree N }`: a spherical-harmonic field read from a PDS SHADR file
when the scenario is checked, so that the run gets the coefficients without reading a file.

The file is read under the scenario's file policy (interpreter/frontend/files.py: inside the
scenario's folder tree or a granted folder, a regular file of at most 16 MiB; a full GRAIL
field to degree 660 is 27 MB, so a user crops it, or names a lower-degree product), parsed by
mis.stdlib.gravity_field to the declared degree. A file that cannot be used is a diagnostic at
the file name with the file's own problems as hints `FILE:LINE:COLUMN: ...` (never its
content). `gravity degree N` without a file takes the shipped GL0660B (degree <= 8).
"""

from __future__ import annotations

from mis.grammar.diagnostics import Diagnostic
from mis.interpreter.frontend.files import FilePolicy, read_named
from mis.interpreter.frontend.model.scenario import GravityDecl, Scenario
from mis.stdlib import gravity_field


def resolve(s: Scenario, policy: FilePolicy) -> list[Diagnostic]:
    """Read the field of every `gravity` declaration into its private `_field`; the problems."""
    diags: list[Diagnostic] = []
    for body in s.bodies:
        if body.gravity is not None:
            body.gravity._field = _field(body.gravity, policy, diags)
    return diags


def _field(g: GravityDecl, policy: FilePolicy, diags: list[Diagnostic]) -> gravity_field.ShadrField | None:
    if g.file is None:
        if g.degree > gravity_field.SHIPPED_DEGREE:
            diags.append(Diagnostic(f"the shipped field ({gravity_field.SHIPPED_NAME}) goes to degree "
                                    f"{gravity_field.SHIPPED_DEGREE}, not {g.degree}", g.span_of("degree"),
                                    code="gravity", hints=("name a SHADR file for a higher degree: "
                                                           '`gravity "field.tab" degree 20`',)))
            return None
        return gravity_field.shipped(g.degree)
    got = read_named(policy, g.file, "SHADR gravity field", g.span_of("file"), "gravity",
                     lambda text: gravity_field.read_shadr(text, g.file, g.degree), gravity_field.ShadrError, diags,
                     file_what="gravity field file")
    return None if got is None else got[0]
