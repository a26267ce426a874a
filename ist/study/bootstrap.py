"""The study's interval: a two-level (seeds, then episodes) percentile bootstrap (:mod:`ist.study`)."""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

N_BOOT = 10_000
CI_LEVEL = 0.95



def _check(level: float, n_boot: int, resample: str) -> None:
    if resample not in ("seeds+episodes", "seeds"):
        raise ValueError(f"resample must be 'seeds+episodes' or 'seeds', got {resample!r}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")


def bootstrap_means(runs: Sequence[Any], rng: np.random.Generator, *, n_boot: int = N_BOOT,
                    resample: str = "seeds+episodes") -> np.ndarray | None:
    """``n_boot`` bootstrap draws of the mean over runs of each run's mean (:func:`bootstrap_ci` says how).

    Draws from ``rng`` (so two calls on one generator give independent draws); None for no runs.
    """
    arrays = [np.atleast_1d(np.asarray(r, dtype=float)) for r in runs]
    if not arrays:
        return None
    if any(a.size == 0 for a in arrays):
        raise ValueError("bootstrap: a run without episodes")
    n_runs = len(arrays)
    means = np.array([a.mean() for a in arrays])
    sizes = np.array([a.size for a in arrays])
    pick = rng.integers(0, n_runs, size=(n_boot, n_runs))
    if resample == "seeds" or (sizes == 1).all():
        draws = means[pick]
    elif all(np.isin(a, (0.0, 1.0)).all() for a in arrays):
        n = sizes[pick]
        draws = rng.binomial(n, means[pick]) / n
    else:
        draws = np.empty((n_boot, n_runs))
        for j, a in enumerate(arrays):
            where = np.flatnonzero(pick.ravel() == j)
            vals = np.empty(where.size)
            chunk = max(1, 2_000_000 // a.size)
            for lo in range(0, where.size, chunk):
                k = min(chunk, where.size - lo)
                vals[lo:lo + k] = a[rng.integers(0, a.size, size=(k, a.size))].mean(axis=1)
            draws.ravel()[where] = vals
    return draws.mean(axis=1)


def _quantiles(stats: np.ndarray | None, level: float) -> tuple[float, float]:
    if stats is None:
        return (math.nan, math.nan)
    lo, hi = np.quantile(stats, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def bootstrap_ci(runs: Sequence[Any], *, level: float = CI_LEVEL, n_boot: int = N_BOOT, seed: int = 0,
                 resample: str = "seeds+episodes") -> tuple[float, float]:
    """Percentile bootstrap interval of the mean over runs of each run's mean (the success rate).

    ``runs``: one entry a seed, each the run's per-episode values (0/1 success flags, or any
    numbers), or a scalar (a run already reduced to its rate: nothing to resample inside it).

    ``resample="seeds+episodes"`` (the study's): ``n_boot`` times, draw len(runs) runs with
    replacement, then within each drawn run draw its episodes with replacement; the statistic is
    the mean over the drawn runs of each one's mean. For 0/1 flags the inner draw is taken in
    closed form (the mean of n flags drawn with replacement from a run with k successes is
    Binomial(n, k/n) / n, exactly), so 10,000 draws cost milliseconds whatever the episode count.
    ``resample="seeds"``: the runs' means only (with 3 seeds only 10 distinct values: coarse).

    Returns the (1 - level)/2 and (1 + level)/2 quantiles; (nan, nan) for no runs. Deterministic
    for a fixed ``seed``.
    """
    _check(level, n_boot, resample)
    return _quantiles(bootstrap_means(runs, np.random.default_rng(seed), n_boot=n_boot, resample=resample), level)


def bootstrap_difference_ci(runs_a: Sequence[Any], runs_b: Sequence[Any], *, level: float = CI_LEVEL,
                            n_boot: int = N_BOOT, seed: int = 0,
                            resample: str = "seeds+episodes") -> tuple[float, float]:
    """Percentile interval of (mean rate of ``runs_a``) - (mean rate of ``runs_b``) from the same bootstrap.

    The two methods' runs are independent (their own seeds and episodes), so each is resampled on
    its own, as :func:`bootstrap_ci` does, ``a`` first then ``b`` from one generator seeded
    ``seed``, and the interval is taken over the ``n_boot`` paired differences. (nan, nan) when
    either side has no runs.
    """
    _check(level, n_boot, resample)
    rng = np.random.default_rng(seed)
    a = bootstrap_means(runs_a, rng, n_boot=n_boot, resample=resample)
    b = bootstrap_means(runs_b, rng, n_boot=n_boot, resample=resample)
    return _quantiles(None if a is None or b is None else a - b, level)
