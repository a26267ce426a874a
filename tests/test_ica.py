"""Tests of ist.ica: PCA spectrum, choice of |Z^|, FastICA (Eq. 5-7), Amari index."""

import numpy as np
import pytest

from ist import ica


def _sources(N: int = 20000, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(N)
    return np.stack([rng.uniform(-1, 1, N), rng.laplace(size=N), np.sign(np.sin(0.013 * t + 0.1))])


@pytest.fixture(scope="module")
def mixed():
    rng = np.random.default_rng(1)
    S = _sources()
    M = rng.normal(size=(6, 3))
    A = M @ S + rng.normal(size=(6, 1)) * 3.0  # non-zero row means
    return A, M


@pytest.mark.parametrize("fun", ["logcosh", "exp", "cube", "sigmoid"])
def test_fastica_recovers_sources(mixed, fun):
    A, M = mixed
    S_hat, W = ica.fastica(A, 3, fun=fun, seed=0)
    assert S_hat.shape == (3, A.shape[1]) and W.shape == (3, 6)
    assert ica.amari_index(W @ M) < 0.05
    np.testing.assert_allclose(S_hat, W @ (A - A.mean(axis=1, keepdims=True)), rtol=0, atol=1e-10)
    # whitened + orthogonal rotation: unit-variance, uncorrelated independent signals
    np.testing.assert_allclose(np.cov(S_hat, bias=True), np.eye(3), atol=1e-8)


def test_fit_ica_parts_and_reconstruction(mixed):
    A, M = mixed
    res = ica.fit_ica(A, 3, fun="logcosh", seed=3)
    assert res.W_P.shape == (3, 6) and res.W_I.shape == (3, 3) and res.mixing.shape == (6, 3)
    assert res.mean.shape == (6, 1) and res.n_iter >= 1
    np.testing.assert_allclose(res.W, res.W_I @ res.W_P, atol=1e-12)
    np.testing.assert_allclose(res.W_I @ res.W_I.T, np.eye(3), atol=1e-8)  # Eq. 7: orthogonal
    np.testing.assert_allclose(res.mean, A.mean(axis=1, keepdims=True))
    # three exact sources in six signals: the rank-3 rebuild is exact
    assert ica.reconstruction_error(A, res) < 1e-10
    np.testing.assert_allclose(res.mixing @ res.S_hat + res.mean, A, atol=1e-8)


def test_reconstruction_error_matches_dropped_variance(mixed):
    A, _ = mixed
    A = A + np.random.default_rng(2).normal(size=A.shape) * 0.3
    shares = ica.pca_spectrum(A)["shares"]
    for k in (1, 2, 3):
        res = ica.fit_ica(A, k, seed=0)
        assert res.S_hat.shape == (k, A.shape[1])
        expected = np.sqrt(1 - ica.variance_kept(shares, k))
        assert ica.reconstruction_error(A, res) == pytest.approx(expected, rel=1e-8)


def test_fastica_is_seeded(mixed):
    A, _ = mixed
    S1, W1 = ica.fastica(A, 3, fun="sigmoid", seed=5)
    S2, W2 = ica.fastica(A, 3, fun="sigmoid", seed=5)
    np.testing.assert_array_equal(W1, W2)
    np.testing.assert_array_equal(S1, S2)


def test_fastica_bad_fun(mixed):
    A, _ = mixed
    with pytest.raises(ValueError, match=r"ica\.fun.*logcosh.*sigmoid"):
        ica.fastica(A, 3, fun="tanh")


def test_pca_spectrum_known_answer():
    # independent rows with variances 9, 4, 1 (exactly, after centring/standardising)
    rng = np.random.default_rng(0)
    X = rng.normal(size=(3, 5000))
    X -= X.mean(axis=1, keepdims=True)
    q, _ = np.linalg.qr(X.T)  # orthonormal columns: uncorrelated, equal norms
    A = (q.T * np.sqrt(5000))[:3] * np.array([[1.0], [3.0], [2.0]]) + 7.0
    sp = ica.pca_spectrum(A)
    np.testing.assert_allclose(sp["eigenvalues"], [9.0, 4.0, 1.0], rtol=1e-10)
    np.testing.assert_allclose(sp["shares"], [9 / 14, 4 / 14, 1 / 14], rtol=1e-10)
    np.testing.assert_allclose(sp["cumulative"], [9 / 14, 13 / 14, 1.0], rtol=1e-10)


def test_choose_n_components_auto_finds_three():
    rng = np.random.default_rng(4)
    S = _sources(5000)
    M, _ = np.linalg.qr(rng.normal(size=(6, 3)))  # three strong, comparable directions
    A = M @ S + 1e-3 * rng.normal(size=(6, 5000))
    shares = ica.pca_spectrum(A)["shares"]
    assert ica.choose_n_components(shares, "auto", 0.98) == 3
    assert ica.choose_n_components(shares, "auto", 0.5) == 1  # shares ~ 0.6, 0.3, 0.1 (variances 2, 1, 1/3)
    assert ica.choose_n_components(shares, "auto", 0.85) == 2
    assert ica.choose_n_components(shares, "auto", 1.0) <= 6
    assert ica.choose_n_components(shares, 4) == 4


@pytest.mark.parametrize("bad", [7, 0, -1, "three", 2.5, True])
def test_choose_n_components_bad_int(bad):
    with pytest.raises(ValueError, match=r"ica\.n_components.*\[1, 6\]"):
        ica.choose_n_components(np.full(6, 1 / 6), bad)


@pytest.mark.parametrize("bad", [0.0, 1.5, -0.1])
def test_choose_n_components_bad_variance(bad):
    with pytest.raises(ValueError, match=r"ica\.variance.*\(0, 1\]"):
        ica.choose_n_components(np.full(6, 1 / 6), "auto", bad)


def test_amari_index():
    rng = np.random.default_rng(0)
    perm = np.eye(4)[[2, 0, 3, 1]] * np.array([3.0, -0.5, 2.0, -7.0])
    assert ica.amari_index(perm) == pytest.approx(0.0, abs=1e-15)
    assert ica.amari_index(rng.normal(size=(4, 4))) > 0.2
    assert ica.amari_index(np.ones((3, 3))) == pytest.approx(1.0)  # worst case
    assert 0.0 <= ica.amari_index(rng.normal(size=(3, 5))) <= 1.0


def test_sampling_noise_flattens_the_sample_spectrum_but_not_the_means_one():
    """6 skills mixing 2 behaviours, each action sampled with independent noise (|Z|, K, N, n)."""
    rng = np.random.default_rng(0)
    Z, K, N, n = 6, 50, 200, 3
    sources = rng.normal(size=(2, N, n))
    mixing = rng.normal(size=(Z, 2))
    behaviour = np.einsum("zs,snd->znd", mixing, sources)
    actions = behaviour[:, None] + 1.0 * rng.normal(size=(Z, K, N, n))
    sp = ica.action_spectra(actions)
    assert sp["samples"]["shares"][:2].sum() < 0.9  # the noise lifts all six eigenvalues
    assert sp["means"]["shares"][:2].sum() > 0.98  # the means keep the two behaviours
    assert ica.choose_n_components(sp["means"]["shares"], "auto", 0.98) == 2
    assert ica.choose_n_components(sp["samples"]["shares"], "auto", 0.98) > 2
