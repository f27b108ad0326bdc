"""Weight-dynamics analyses of one trial (paper, Methods "Hebbian weight dynamics"; METHOD.md 5).

Arrays are those of `hebbx.sim.rollout` records for one world, time first:
light (T, N) in 0..255, weights (T, N, P) (T records, N robots, P weights per robot).

- `mean_swarm_light`:    l_t = mean over robots of the light under them (paper eq. fitness_t).
- `weight_autocorrelation`: c(tau) = sum_t w(t + tau) w(t) per weight per robot (the raw
  `numpy.correlate` of the series with itself, no mean removed, no normalisation), averaged
  over all N x P series (paper eq. autocor), for lags tau = 0 .. T-1 in records.
- `across_robot_std`:    std(t) = mean over weights of the std across robots (numpy.std,
  ddof 0; paper eq. meanstd). Zero when every robot holds the same network.
- `weight_histograms`:   histograms of all N x P weights at chosen times (default: 0, 150,
  300, 450, 600 s for a 600 s trial, paper Appendix "Weight distribution").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

G_MAX = 255.0


def mean_swarm_light(light: np.ndarray, normalise: bool = False) -> np.ndarray:
    """Mean light of the swarm per record: (..., T, N) -> (..., T); / 255 if `normalise`."""
    light = np.asarray(light, dtype=np.float64)
    if light.ndim < 2:
        raise ValueError(f"light: expected (..., T, N), got shape {light.shape}")
    mean = light.mean(axis=-1)
    return mean / G_MAX if normalise else mean


def _check_weights(weights: np.ndarray) -> np.ndarray:
    weights = np.asarray(weights, dtype=np.float64)
    if weights.ndim != 3:
        raise ValueError(f"weights: expected (T, N, P), got shape {weights.shape}")
    return weights


def weight_autocorrelation(weights: np.ndarray, normalise: bool = False) -> np.ndarray:
    """Mean weight autocorrelation c(tau), tau = 0 .. T-1 (in records): (T, N, P) -> (T,).

    Default (the paper's): the raw c(tau) = sum_{t=0}^{T-1-tau} w(t + tau) w(t) of each series,
    i.e. the non-negative-lag half of `numpy.correlate(w, w, "full")`, averaged over series.
    It is not mean-subtracted and not divided by the number of overlapping terms, so with
    weights that grow without bound it is dominated by the largest weights.
    `normalise=True`: each series' c(tau) / c(0) first, then the mean over series (every
    series counts equally; all-zero series, whose c(0) is 0, are left out).

    Computed with a zero-padded FFT, which gives the same sums as numpy.correlate in
    O(T log T) per series instead of O(T^2).
    """
    weights = _check_weights(weights)
    n_t = weights.shape[0]
    series = weights.reshape(n_t, -1)
    size = 1 << int(np.ceil(np.log2(max(2 * n_t - 1, 1))))  # no circular wrap-around
    spectrum = np.fft.rfft(series, n=size, axis=0)
    per_series = np.fft.irfft(spectrum * spectrum.conj(), n=size, axis=0)[:n_t]
    if not normalise:
        return per_series.mean(axis=1)
    c0 = (series * series).sum(axis=0)  # exact c(0)
    keep = c0 > 0
    if not keep.any():
        raise ValueError("weights: every series is all zeros; c(tau)/c(0) is undefined")
    return (per_series[:, keep] / c0[keep]).mean(axis=1)


def across_robot_std(weights: np.ndarray, ddof: int = 0) -> np.ndarray:
    """Mean over weights of the std across robots, per record: (T, N, P) -> (T,)."""
    weights = _check_weights(weights)
    return weights.std(axis=1, ddof=ddof).mean(axis=1)


def default_snapshot_times(trial_s: float, count: int = 5) -> tuple[float, ...]:
    """Equally spaced snapshot times 0 .. trial_s: (0, 150, 300, 450, 600) for 600 s."""
    return tuple(float(t) for t in np.linspace(0.0, trial_s, count))


def snapshot_indices(times_s: np.ndarray, at_s: Sequence[float]) -> np.ndarray:
    """Index of the record nearest each requested time (times_s ascending)."""
    times_s = np.asarray(times_s, dtype=np.float64)
    if times_s.ndim != 1 or times_s.size == 0:
        raise ValueError("times_s: need a non-empty 1-D array of record times")
    at = np.asarray(at_s, dtype=np.float64)
    spacing = np.median(np.diff(times_s)) if times_s.size > 1 else 0.0
    outside = (at < times_s[0] - spacing) | (at > times_s[-1] + spacing)
    if outside.any():
        raise ValueError(
            f"snapshot times {at[outside].tolist()} s lie outside the records "
            f"({times_s[0]:g} .. {times_s[-1]:g} s)"
        )
    return np.abs(times_s[None, :] - at[:, None]).argmin(axis=1)


@dataclass(frozen=True)
class Histograms:
    times_s: np.ndarray  # (K,) the record times actually used
    edges: list[np.ndarray]  # K arrays of bin edges
    counts: list[np.ndarray]  # K arrays of counts (or densities)


def weight_histograms(
    weights: np.ndarray,
    times_s: np.ndarray,
    at_s: Sequence[float] = (0.0, 150.0, 300.0, 450.0, 600.0),
    bins: int = 40,
    ranges: Sequence[tuple[float, float]] | None = None,
    density: bool = True,
) -> Histograms:
    """Histogram of all N x P weights at the records nearest `at_s`.

    `ranges` (one (lo, hi) per time) fixes the bins, e.g. to share them between the static and
    dynamic trial; by default each time spans its own min..max."""
    weights = _check_weights(weights)
    times_s = np.asarray(times_s, dtype=np.float64)
    if times_s.shape != (weights.shape[0],):
        raise ValueError(
            f"times_s: expected {weights.shape[0]} record times, got shape {times_s.shape}"
        )
    idx = snapshot_indices(times_s, at_s)
    if ranges is not None and len(ranges) != len(idx):
        raise ValueError(f"ranges: need one (lo, hi) per time ({len(idx)}), got {len(ranges)}")
    edges, counts = [], []
    for k, i in enumerate(idx):
        values = weights[i].ravel()
        rng = None if ranges is None else ranges[k]
        c, e = np.histogram(values, bins=bins, range=rng, density=density)
        counts.append(c)
        edges.append(e)
    return Histograms(times_s=times_s[idx], edges=edges, counts=counts)
