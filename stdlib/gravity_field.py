"""Reading a spherical-harmonic gravity field in the PDS SHADR `.tab` format, and the shipped field.

Pure Python (no numpy): `mis check` and the language server read the file a scenario names
(`body Moon { gravity "field.tab" degree 8 }`, resolved by interpreter/frontend/gravity_file.py).

The format (PDS Geosciences Node, SHADR: "Spherical Harmonic ASCII Data Record", the form of
every GRAIL, LRO, Kaguya and Lunar Prospector field in the PDS, e.g. `jggrx_0660b_sha.tab`):

- a header record of comma-separated numbers: reference radius (km), GM (km^3/s^2), sigma GM,
  degree of the field, order of the field, normalization state (0 unnormalized, 1 fully
  normalized, 2 other), reference longitude and latitude (deg) [a few files add more columns,
  which are ignored];
- then one record per coefficient: degree n, order m, C_nm, S_nm, sigma C_nm, sigma S_nm.

`read_shadr(text, name, degree)` returns a `ShadrField` with the coefficients of degree <= `degree`
(the rest of a large file is not parsed: a degree-8 read of a 660 x 660 file reads 45 records).
Every problem of the records read is reported at once in one `ShadrError`, each with its line
and column. Only fully normalized fields (state 1) are accepted: they are what the acceleration
(mis.stdlib.harmonics) takes, and every GRAIL field is one.

The shipped field `GL0660B_TO8` (`shipped()`): the first 8 x 8 of GL0660B, the JPL GRAIL
primary-mission lunar gravity field (Konopliv, A. S., et al. (2013), "The JPL lunar gravity
field to spherical harmonic degree 660 from the GRAIL Primary Mission", J. Geophys. Res. Planets
118, 1415-1434; NASA PDS GRAIL-L-LGRS-5-RDR-V1.0, product JGGRX_0660B_SHA.TAB, released
2013-02-05). Fully normalized, reference radius 1738.0 km, GM 4902.8003055554 km^3/s^2, in the
DE421 lunar principal-axis frame, degree 2 without the permanent tide. The file
`stdlib/data/jggrx_0660b_sha_to8.tab` holds the product's header record (its degree and order
columns set to 8) and its coefficient records of degrees 1 to 8, unaltered.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib.resources import files

SHIPPED = "jggrx_0660b_sha_to8.tab"
SHIPPED_NAME = "GL0660B (first 8 x 8)"
SHIPPED_DEGREE = 8


@dataclass(frozen=True)
class Issue:
    line: int
    column: int
    message: str


class ShadrError(ValueError):
    """The problems of a SHADR file, each at its line and column."""

    def __init__(self, name: str, issues: list[Issue]):
        super().__init__(f"{name}: " + "; ".join(f"{i.line}:{i.column}: {i.message}" for i in issues))
        self.name, self.issues = name, issues


@dataclass(frozen=True)
class ShadrField:
    """A fully normalized field to `degree`: c[n][m], s[n][m] (lists of lists, n = 0..degree)."""

    name: str
    radius: float  # km
    gm: float  # km^3/s^2
    degree: int  # the degree read (<= the file's)
    file_degree: int
    c: tuple[tuple[float, ...], ...] = field(repr=False)
    s: tuple[tuple[float, ...], ...] = field(repr=False)

    def coefficient_count(self) -> int:
        return (self.degree + 1) * (self.degree + 2) // 2


def _numbers(line: str, lineno: int, issues: list[Issue]) -> list[tuple[float, int]] | None:
    """The comma-separated numbers of a record, each with its 1-based column."""
    out, column = [], 1
    for part in line.split(","):
        text = part.strip()
        col = column + (len(part) - len(part.lstrip()))
        column += len(part) + 1
        if not text:
            continue
        try:
            out.append((float(text.replace("D", "E").replace("d", "e")), col))
        except ValueError:
            issues.append(Issue(lineno, col, f"'{text}' is not a number"))
            return None
    return out


def _header(line: str, issues: list[Issue]) -> tuple[float, float, int, int] | None:
    nums = _numbers(line, 1, issues)
    if nums is None:
        return None
    if len(nums) < 6:
        issues.append(Issue(1, 1, f"the header record has {len(nums)} numbers; SHADR's has at least 6 "
                                  "(radius, GM, sigma GM, degree, order, normalization state)"))
        return None
    (radius, _), (gm, gcol), _, (deg, dcol), _, (norm, ncol) = nums[:6]
    if not radius > 0.0:
        issues.append(Issue(1, nums[0][1], "the reference radius must be positive (km)"))
    if not gm > 0.0:
        issues.append(Issue(1, gcol, "GM must be positive (km^3/s^2)"))
    if deg != int(deg) or deg < 2:
        issues.append(Issue(1, dcol, "the degree of the field must be a whole number >= 2"))
    if norm != 1.0:
        issues.append(Issue(1, ncol, f"normalization state {norm:g}: mis reads fully normalized fields "
                                     "(state 1) only"))
    return (radius, gm, int(deg), int(norm)) if not issues else None


def read_shadr(text: str, name: str = "<field>", degree: int | None = None) -> ShadrField:
    """The field of a SHADR text to `degree` (default: the file's); ShadrError with every problem."""
    lines = text.splitlines()
    issues: list[Issue] = []
    if not lines or not lines[0].strip():
        raise ShadrError(name, [Issue(1, 1, "empty file: a SHADR file starts with its header record")])
    head = _header(lines[0], issues)
    if head is None:
        raise ShadrError(name, issues)
    radius, gm, file_degree, _ = head
    want = file_degree if degree is None else degree
    if want > file_degree:
        raise ShadrError(name, [Issue(1, 1, f"degree {want} asked for, but the field goes to degree "
                                            f"{file_degree}")])
    c = [[0.0] * (n + 1) for n in range(want + 1)]
    s = [[0.0] * (n + 1) for n in range(want + 1)]
    seen: set[tuple[int, int]] = set()
    c[0][0] = 1.0
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        nums = _numbers(line, lineno, issues)
        if nums is None:
            continue
        if len(nums) < 4:
            issues.append(Issue(lineno, 1, f"a coefficient record has n, m, C, S (and sigmas); this one "
                                           f"has {len(nums)} numbers"))
            continue
        (n, ncol), (m, mcol), (cv, _), (sv, _) = nums[:4]
        if n != int(n) or m != int(m) or n < 0 or m < 0 or m > n:
            issues.append(Issue(lineno, mcol if n == int(n) and n >= 0 else ncol,
                                f"degree {n:g} and order {m:g}: need whole numbers 0 <= m <= n"))
            continue
        n, m = int(n), int(m)
        if n > want:
            break  # SHADR orders records by degree: the rest is not needed
        if (n, m) in seen:
            issues.append(Issue(lineno, ncol, f"a second record for degree {n} order {m}"))
            continue
        seen.add((n, m))
        c[n][m], s[n][m] = cv, sv
        if len(issues) >= 20:
            break
    missing = [(n, m) for n in range(2, want + 1) for m in range(n + 1) if (n, m) not in seen]
    if missing and not issues:
        n, m = missing[0]
        issues.append(Issue(len(lines), 1, f"{len(missing)} coefficients of degree <= {want} are missing, "
                                           f"the first degree {n} order {m}"))
    if issues:
        raise ShadrError(name, issues)
    return ShadrField(name, radius, gm, want, file_degree, tuple(map(tuple, c)), tuple(map(tuple, s)))


def shipped_text() -> str:
    """The text of the shipped field (GL0660B to degree 8)."""
    return files("mis.stdlib").joinpath("data", SHIPPED).read_text(encoding="utf-8")


def shipped(degree: int = SHIPPED_DEGREE) -> ShadrField:
    """The shipped field, GL0660B's first 8 x 8 (module doc), to `degree` <= 8."""
    return read_shadr(shipped_text(), SHIPPED_NAME, degree)
