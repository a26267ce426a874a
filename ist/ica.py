"""Independent actions from primitive actions: PCA whitening and FastICA (paper Sec. 4.2, Eq. 5-7).

The mixed signals are the flattened primitive actions, one row per primitive skill
(``A`` is ``|Z| x N``, ``N = n K |S~|``; see :func:`ist.collect.flatten_all`). Eq. 5 asks for

    A_hat = W_I W_P (A - mean),

where ``W_P`` (``|Z^| x |Z|``) is the PCA whitening onto the leading ``|Z^|`` principal
directions and ``W_I`` (``|Z^| x |Z^|``) the FastICA rotation found by the fixed-point
update of Eq. 6 with the symmetric orthogonalisation of Eq. 7 (scikit-learn's "parallel"
FastICA). Here the PCA part is computed explicitly (so ``W_P`` can be saved and the
spectrum of Figure 1 reported) and scikit-learn's ``FastICA(whiten=False,
algorithm="parallel")`` finds ``W_I`` on the whitened signals.

Conventions (all float64):

* ``mean`` is the per-row mean, shape ``(|Z|, 1)``.
* The "cross-correlation matrix" of the paper is the ``|Z| x |Z|`` covariance of the
  centred signals, ``C = (A - mean)(A - mean)^T / N``.
* ``W_P = diag(lambda_1..k)^(-1/2) E_k^T``, so the whitened signals have identity
  covariance; ``W_I`` is orthogonal, hence every row of ``S_hat`` has unit variance
  (the sign and order of independent components are arbitrary, as always with ICA).
* ``mixing = pinv(W)`` (``|Z| x |Z^|``) rebuilds ``A ~= mixing @ S_hat + mean``; the error
  is exactly the variance in the discarded principal directions.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np
from sklearn.decomposition import FastICA

FUNS = ("logcosh", "exp", "cube", "sigmoid")


def _sigmoid_g(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The paper's nonlinearity for Eq. 6, in scikit-learn's callable ``fun`` format.

    The paper writes g(x) = 1 / (1 + e^-x) with g'(x) = -e^-x / (1 + e^-x); that
    derivative is wrong: the sigmoid's derivative is g'(x) = sigma(x) (1 - sigma(x)).
    We use the centred sigmoid g(x) = sigma(x) - 1/2 (= tanh(x/2) / 2), which has the same
    derivative. The centring changes nothing in exact arithmetic: the whitened signals
    have zero mean, so the constant 1/2 adds E[z] / 2 = 0 to E[z g(w^T z)] in Eq. 6; it
    makes g odd, as FastICA's contrast theory assumes, and avoids summing a large constant
    in floating point. The resulting contrast is G(x) = log cosh(x / 2), i.e. scikit-learn's
    logcosh with alpha = 1/2, which separates both sub- and super-Gaussian sources.

    Returns ``(g(x), mean of g'(x) over the last axis)``.
    """
    s = 1.0 / (1.0 + np.exp(-x))
    return s - 0.5, (s * (1.0 - s)).mean(axis=-1)


def _fun_for_sklearn(fun: str) -> str | Callable:
    if fun not in FUNS:
        raise ValueError(f"ica.fun must be one of {list(FUNS)}, got {fun!r}")
    return _sigmoid_g if fun == "sigmoid" else fun


@dataclass
class ICAResult:
    """Everything the ``pca_fastica`` stage saves.

    Attributes:
        W_P: PCA whitening, ``(k, |Z|)``.
        W_I: FastICA rotation (orthogonal), ``(k, k)``.
        W: unmixing ``W_I @ W_P``, ``(k, |Z|)``.
        mean: per-row mean of ``A``, ``(|Z|, 1)``.
        mixing: ``pinv(W)``, ``(|Z|, k)``; ``A ~= mixing @ S_hat + mean``.
        S_hat: independent signals ``W @ (A - mean)``, ``(k, N)``.
        eigenvalues: the full PCA spectrum, descending, ``(|Z|,)``.
        n_iter: FastICA iterations used.
    """

    W_P: np.ndarray
    W_I: np.ndarray
    W: np.ndarray
    mean: np.ndarray
    mixing: np.ndarray
    S_hat: np.ndarray
    eigenvalues: np.ndarray
    n_iter: int


def _check_signals(A: np.ndarray) -> np.ndarray:
    A = np.asarray(A, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] < 1 or A.shape[1] < 2:
        raise ValueError(f"A must be a 2-D array |Z| x N with N >= 2, got shape {A.shape}")
    return A


def _covariance(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = A.mean(axis=1, keepdims=True)
    Ac = A - mean
    return mean, (Ac @ Ac.T) / A.shape[1]


def pca_spectrum(A_flat: np.ndarray) -> dict[str, np.ndarray]:
    """PCA spectrum of the mixed signals (the paper's Figure 1).

    Args:
        A_flat: ``(|Z|, N)`` mixed signals as rows.

    Returns:
        dict of float64 arrays of length ``|Z|``: ``eigenvalues`` of the ``|Z| x |Z|``
        covariance of the centred signals (``(A - mean)(A - mean)^T / N``), sorted
        descending and clipped at 0; ``shares`` (eigenvalue / sum); ``cumulative``
        (cumulative share, the last entry is 1).
    """
    A = _check_signals(A_flat)
    _, C = _covariance(A)
    eig = np.clip(np.linalg.eigvalsh(C)[::-1], 0.0, None)
    total = eig.sum()
    if total <= 0:
        raise ValueError("A_flat has zero variance: every signal is constant")
    shares = eig / total
    return {"eigenvalues": eig, "shares": shares, "cumulative": np.cumsum(shares)}


def action_spectra(actions: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """The PCA spectrum of the skills' actions ``(|Z|, K, N, n)`` two ways (:func:`pca_spectrum` each).

    ``samples``: on the K-sample actions, flattened as Eq. 4-5 (footnote 1) has it. ``means``: on
    the per-state means over the K samples. Sample k of skill z and of skill z' at one state are
    drawn independently, so sampling noise adds only to the diagonal of the |Z| x |Z| covariance,
    lifts every eigenvalue and flattens the first spectrum; the second shows how the skills'
    behaviours correlate.
    """
    from ist.collect import flatten_all

    actions = np.asarray(actions, dtype=float)
    return {"samples": pca_spectrum(flatten_all(actions)),
            "means": pca_spectrum(flatten_all(actions.mean(axis=1, keepdims=True)))}


def variance_kept(shares: np.ndarray, k: int) -> float:
    """Share of the total variance kept by the leading ``k`` principal components."""
    shares = np.asarray(shares, dtype=np.float64)
    if not 0 <= k <= len(shares):
        raise ValueError(f"ica.n_components must be in [0, {len(shares)}], got {k}")
    return float(shares[:k].sum())


def choose_n_components(shares: np.ndarray, n_components: int | str = "auto", variance: float = 0.98) -> int:
    """The number of independent skills ``|Z^|``.

    Args:
        shares: eigenvalue shares, descending (``pca_spectrum(A)["shares"]``).
        n_components: an int in ``[1, |Z|]``, or ``"auto"``: the fewest leading
            components whose cumulative share reaches ``variance``.
        variance: target cumulative share for ``"auto"``, in ``(0, 1]``.
    """
    shares = np.asarray(shares, dtype=np.float64)
    n = len(shares)
    if isinstance(variance, bool) or not isinstance(variance, (int, float)) or not 0.0 < variance <= 1.0:
        raise ValueError(f"ica.variance must be a number in (0, 1], got {variance!r}")
    if isinstance(n_components, str):
        if n_components != "auto":
            raise ValueError(f"ica.n_components must be 'auto' or an int in [1, {n}], got {n_components!r}")
        cumulative = np.cumsum(shares)
        # a tiny tolerance so that variance=1.0 does not fail on float rounding
        return int(min(np.searchsorted(cumulative, variance - 1e-12) + 1, n))
    if isinstance(n_components, bool) or not isinstance(n_components, (int, np.integer)):
        raise ValueError(f"ica.n_components must be 'auto' or an int in [1, {n}], got {n_components!r}")
    if not 1 <= n_components <= n:
        raise ValueError(f"ica.n_components must be 'auto' or an int in [1, {n}], got {n_components}")
    return int(n_components)


def fit_ica(
    A: np.ndarray,
    n_components: int,
    fun: str = "logcosh",
    seed: int = 0,
    max_iter: int = 1000,
    tol: float = 1e-6,
) -> ICAResult:
    """PCA whitening then parallel FastICA (Eq. 5-7) of the mixed signals ``A`` (``|Z| x N``).

    Args:
        A: mixed signals as rows, ``(|Z|, N)``.
        n_components: ``|Z^|``, an int in ``[1, |Z|]`` (see :func:`choose_n_components`).
        fun: FastICA nonlinearity: ``logcosh``, ``exp``, ``cube`` (scikit-learn's) or
            ``sigmoid`` (the paper's; see :func:`_sigmoid_g` for the corrected derivative).
        seed: seeds FastICA's random initial rotation.
        max_iter, tol: FastICA's stopping rule (change of the rotation below ``tol``).

    Returns:
        :class:`ICAResult` with ``S_hat = W @ (A - mean)`` computed exactly that way.
    """
    A = _check_signals(A)
    g = _fun_for_sklearn(fun)
    n_components = choose_n_components(np.ones(A.shape[0]) / A.shape[0], n_components)
    mean, C = _covariance(A)
    eig, vec = np.linalg.eigh(C)
    order = np.argsort(eig)[::-1]
    eig, vec = eig[order], vec[:, order]
    vec = vec * np.sign(vec[np.abs(vec).argmax(axis=0), np.arange(vec.shape[1])])  # deterministic signs
    lead = eig[:n_components]
    if lead[-1] <= np.finfo(np.float64).eps * max(eig[0], 1e-300) * 10:
        raise ValueError(
            f"ica.n_components={n_components} exceeds the rank of the signals "
            f"(eigenvalues {eig.tolist()}); choose fewer components"
        )
    W_P = vec[:, :n_components].T / np.sqrt(lead)[:, None]
    Z = W_P @ (A - mean)  # whitened, identity covariance

    if n_components == 1:
        W_I, n_iter = np.ones((1, 1)), 0  # nothing to rotate
    else:
        ica = FastICA(whiten=False, fun=g, algorithm="parallel", max_iter=max_iter, tol=tol, random_state=seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=UserWarning)  # "Ignoring n_components with whiten=False"
            ica.fit(Z.T)
        W_I, n_iter = ica.components_.astype(np.float64), int(ica.n_iter_)
    W = W_I @ W_P
    S_hat = W @ (A - mean)
    return ICAResult(
        W_P=W_P,
        W_I=W_I,
        W=W,
        mean=mean,
        mixing=np.linalg.pinv(W),
        S_hat=S_hat,
        eigenvalues=np.clip(eig, 0.0, None),
        n_iter=n_iter,
    )


def fastica(
    A: np.ndarray,
    n_components: int,
    fun: str = "logcosh",
    seed: int = 0,
    max_iter: int = 1000,
    tol: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray]:
    """The DESIGN.md contract: ``(S_hat, W)`` with ``S_hat = W @ (A - A.mean(axis=1, keepdims=True))``.

    ``A`` is ``|Z| x N``; ``S_hat`` is ``n_components x N``, ``W = W_I W_P`` is
    ``n_components x |Z|``. See :func:`fit_ica` for the arguments.
    """
    res = fit_ica(A, n_components, fun=fun, seed=seed, max_iter=max_iter, tol=tol)
    return res.S_hat, res.W


def reconstruction_error(A: np.ndarray, result: ICAResult) -> float:
    """Relative Frobenius error of rebuilding the primitive signals from the independent ones.

    ``||A - (mixing @ S_hat + mean)||_F / ||A - mean||_F``: relative to the centred
    signals, so it measures what the dropped components lose (it equals
    ``sqrt(1 - variance_kept(shares, k))``) and is not flattered by a large mean.
    """
    A = _check_signals(A)
    centred = A - result.mean
    err = centred - result.mixing @ result.S_hat
    return float(np.linalg.norm(err) / np.linalg.norm(centred))


def amari_index(P: np.ndarray) -> float:
    """Amari performance index of a (square or rectangular) matrix, normalised to ``[0, 1]``.

    For ``P = W @ M`` (unmixing times true mixing), 0 means ``P`` is a scaled permutation
    (perfect separation up to the ICA ambiguities):

        (1 / (2 m (n - 1))) sum_i (sum_j |p_ij| / max_j |p_ij| - 1)
      + (1 / (2 n (m - 1))) sum_j (sum_i |p_ij| / max_i |p_ij| - 1)

    for ``P`` of shape ``(m, n)``; for square ``P`` this is the usual normalised index.
    """
    P = np.abs(np.asarray(P, dtype=np.float64))
    if P.ndim != 2 or min(P.shape) < 2:
        raise ValueError(f"P must be a 2-D matrix of at least 2 x 2, got shape {P.shape}")
    m, n = P.shape
    if np.any(P.max(axis=1) == 0) or np.any(P.max(axis=0) == 0):
        return 1.0
    rows = (P.sum(axis=1) / P.max(axis=1) - 1).sum() / (m * (n - 1))
    cols = (P.sum(axis=0) / P.max(axis=0) - 1).sum() / (n * (m - 1))
    return float(0.5 * (rows + cols))
