"""Multiple-comparison corrections over a family of p-values: Bonferroni's and Holm's
step-down, each in input order."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

import numpy as np

Correction = Literal["bonferroni", "holm"]


def check_correction(correction: str) -> None:
    """ValueError unless ``correction`` names one of the corrections here."""
    if correction not in ("bonferroni", "holm"):
        raise ValueError(f"unknown correction '{correction}' (use bonferroni or holm)")


def _family_p(pvalues: Iterable[float] | np.ndarray, m: int | None) -> tuple[np.ndarray, int]:
    p = np.asarray(
        list(pvalues) if not isinstance(pvalues, np.ndarray) else pvalues, dtype=float
    ).reshape(-1)
    finite = p[~np.isnan(p)]
    if np.any((finite < 0.0) | (finite > 1.0)):
        raise ValueError("p-values must lie in [0, 1]")
    size = int(p.size) if m is None else int(m)
    if size < p.size:
        raise ValueError(f"family size m={size} is smaller than the {p.size} p-values given")
    return p, size


def bonferroni(pvalues: Iterable[float] | np.ndarray, m: int | None = None) -> np.ndarray:
    """min(1, p * m) in input order. m defaults to the number of p-values (nan included:
    an untestable hypothesis still belongs to the declared family); nan stays nan."""
    p, size = _family_p(pvalues, m)
    return np.minimum(1.0, p * size)


def holm(pvalues: Iterable[float] | np.ndarray, m: int | None = None) -> np.ndarray:
    """Holm's step-down adjusted p-values in input order (monotone in the sorted order).

    The j-th smallest (0-based) is multiplied by (m - j), then a running maximum is taken.
    With m larger than the number of p-values, the unseen hypotheses are taken to rank last,
    which is the conservative choice. nan stays nan and takes no rank.
    """
    p, size = _family_p(pvalues, m)
    out = np.full(p.shape, np.nan)
    order = [i for i in np.argsort(p, kind="stable") if not np.isnan(p[i])]
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (size - rank) * p[i]))
        out[i] = running
    return out
