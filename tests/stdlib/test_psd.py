"""The pure-Python positive semi-definiteness test (stdlib/psd.py) against numpy's eigenvalues of
the same matrices scaled to unit diagonal: random PSD matrices with variances over 24 decades,
matrices pushed just past definiteness, zero variances, non-finite entries."""

from __future__ import annotations

import numpy as np
import pytest

from mis.stdlib.psd import semi_definite


def scaled_min_eigenvalue(m: np.ndarray) -> float:
    d = np.sqrt(np.diag(m))
    return float(np.linalg.eigvalsh(m / np.outer(d, d))[0])


@pytest.mark.parametrize("seed", range(20))
def test_agrees_with_numpys_eigenvalues_of_the_scaled_matrix(seed):
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((6, 6))
    c = a @ a.T
    scale = np.diag(10.0 ** rng.uniform(-12, 12, 6))  # variances over 24 decades
    good = scale @ c @ scale
    assert scaled_min_eigenvalue(good) > 0 and semi_definite(good.tolist())
    # a rank-one push past definiteness along the scaled matrix's weakest direction
    d = np.sqrt(np.diag(good))
    lam, vec = np.linalg.eigh(good / np.outer(d, d))
    bad_scaled = good / np.outer(d, d) - (lam[0] + 1e-3) * np.outer(vec[:, 0], vec[:, 0])
    bad = bad_scaled * np.outer(d, d)
    assert scaled_min_eigenvalue(bad) < -1e-4 and not semi_definite(bad.tolist())


def test_zero_variances_and_non_finite_entries():
    m = np.diag([1.0, 0.0, 4.0, 1.0, 1.0, 1.0])
    assert semi_definite(m.tolist())
    m[1, 0] = m[0, 1] = 0.1  # a correlation with a zero variance: no such errors
    assert not semi_definite(m.tolist())
    assert not semi_definite([[float("inf"), 0.0], [0.0, 1.0]])
    assert not semi_definite([[-1.0, 0.0], [0.0, 1.0]])
