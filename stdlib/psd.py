"""Positive semi-definiteness of a small symmetric matrix in pure Python (no numpy), for the
places that must not import the numeric stack: the front end's covariance check and reading an
OPM at check time. The run's own check is stdlib/estimation.py check_covariance (numpy)."""

from __future__ import annotations

import math
from collections.abc import Sequence


def semi_definite(m: Sequence[Sequence[float]], tol: float = 1e-10) -> bool:
    """Whether the symmetric `m` is positive semi-definite to a relative `tol`: scaled to unit
    diagonal (a correlation matrix; a zero variance must have a zero row), the Cholesky
    factorisation of the scaled matrix + tol I exists (Golub & Van Loan, Matrix Computations,
    4th ed., alg. 4.2.1). Scaling makes the test independent of the units and of a spread of
    variances over many decades."""
    n = len(m)
    if any(not math.isfinite(x) for row in m for x in row):
        return False
    d = [m[i][i] for i in range(n)]
    if any(v < 0.0 for v in d):
        return False
    keep = [i for i in range(n) if d[i] > 0.0]
    if any(m[i][j] != 0.0 for i in range(n) if d[i] == 0.0 for j in range(n)):
        return False
    c = [[m[i][j] / math.sqrt(d[i] * d[j]) for j in keep] for i in keep]
    k = len(c)
    low = [[0.0] * k for _ in range(k)]
    for j in range(k):
        pivot = c[j][j] + tol - sum(low[j][q] ** 2 for q in range(j))
        if not pivot > 0.0:
            return False
        low[j][j] = math.sqrt(pivot)
        for i in range(j + 1, k):
            low[i][j] = (c[i][j] - sum(low[i][q] * low[j][q] for q in range(j))) / low[j][j]
    return True
