"""Tolerances that say what they mean (imported by the tests; not a conftest).

- Same binary, same inputs: bit for bit (``np.array_equal``). Used where that is the claim:
  reproducibility, the C hot loop against the Python loop, fast path against slow path.
- A formula evaluated in C and in Python: ``REL_FORMULA`` (libm may round the last bit
  differently; a few ulp of a few operations).
- A result of LAPACK (Riccati, eigenvalues, least squares): ``assert_normwise``. These
  algorithms are backward stable: the forward error of each entry is bounded by the
  conditioning times the machine epsilon times the *norm* of the result, not the size of the
  entry. Different numpy/scipy/OpenBLAS builds order their floating-point operations
  differently, so an entry much smaller than the matrix norm (the LQR's 4e-6 cross gains next to
  its 2 V/rad gains) legitimately changes in its 8th digit. ``LAPACK_NORMWISE`` = 1e-10 of the
  norm: about 1e6 times the machine epsilon (the problems here have condition numbers well
  below that), far below any change a design decision makes (a weight changed by 1 % moves the
  gains by about 1e-3 of their norm).
"""
from __future__ import annotations

import numpy as np

REL_FORMULA = 1e-12
LAPACK_NORMWISE = 1e-10


def assert_normwise(actual, expected, tol: float = LAPACK_NORMWISE, what: str = "") -> None:
    """max |actual - expected| <= tol * max |expected| (the normwise bound of a backward-stable solver)."""
    a, e = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert a.shape == e.shape, f"{what}: shape {a.shape} != {e.shape}"
    scale = float(np.max(np.abs(e))) if e.size else 0.0
    err = float(np.max(np.abs(a - e))) if e.size else 0.0
    assert err <= tol * scale, f"{what}: max |difference| {err:.3g} > {tol:g} x norm {scale:.3g}"
