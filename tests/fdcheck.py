"""Finite-difference checks shared by the tests (numpy only)."""

from __future__ import annotations

from typing import Callable

import numpy as np


def central_jacobian(residual: Callable[[np.ndarray], np.ndarray], x0: np.ndarray,
                     h: float) -> np.ndarray:
    """(m, n) second-order central differences of ``residual`` (R^n -> R^m) at x0 (n,):
    column j is (r(x0 + h e_j) - r(x0 - h e_j)) / (2 h)."""
    cols = []
    for j in range(len(x0)):
        e = np.zeros(len(x0))
        e[j] = h
        cols.append((np.asarray(residual(x0 + e)) - np.asarray(residual(x0 - e))) / (2 * h))
    return np.stack(cols, axis=-1)
