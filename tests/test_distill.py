"""Tests of ist.distill: targets (Eq. 8), the Gaussian KL (Eq. 9), SkillNet and its training."""

import math

import numpy as np
import pytest
import torch

from ist import distill


def test_targets_mean_std_and_floor():
    rng = np.random.default_rng(0)
    A_hat = rng.normal(size=(3, 5, 4, 2))
    A_hat[1, :, 2, :] = 0.7  # K identical samples: std 0, floored
    mu, sigma = distill.targets(A_hat)
    assert mu.shape == sigma.shape == (3, 4, 2) and mu.dtype == np.float32
    np.testing.assert_allclose(mu, A_hat.mean(axis=1), rtol=1e-6)
    np.testing.assert_allclose(sigma[0], A_hat[0].std(axis=0), rtol=1e-6)  # population std (ddof=0)
    np.testing.assert_allclose(sigma[1, 2], distill.SIGMA_EPS)
    np.testing.assert_allclose(mu[1, 2], 0.7, rtol=1e-6)
    assert np.all(sigma > 0)


def test_gaussian_kl_known_values():
    # KL(N(0,1) || N(1,2)) = log 2 + (1 + 1) / (2 * 4) - 1/2 per dim
    per_dim = math.log(2) + 2 / 8 - 0.5
    kl = distill.gaussian_kl(torch.zeros(2, 3), torch.ones(2, 3), torch.ones(2, 3), 2 * torch.ones(2, 3))
    assert kl.shape == (2,)
    np.testing.assert_allclose(kl.numpy(), 3 * per_dim, rtol=1e-6)
    # KL(N(1, 0.5) || N(-1, 1)) = log 2 + (0.25 + 4) / 2 - 1/2
    kl = distill.gaussian_kl(torch.tensor([[1.0]]), torch.tensor([[0.5]]), torch.tensor([[-1.0]]), torch.tensor([[1.0]]))
    assert kl.item() == pytest.approx(math.log(2) + 4.25 / 2 - 0.5, rel=1e-6)
    # zero for equal distributions, and asymmetric
    mu, std = torch.randn(5, 4), torch.rand(5, 4) + 0.1
    np.testing.assert_allclose(distill.gaussian_kl(mu, std, mu, std).numpy(), 0.0, atol=1e-6)
    a = distill.gaussian_kl(torch.zeros(1, 1), torch.ones(1, 1), torch.zeros(1, 1), 2 * torch.ones(1, 1))
    b = distill.gaussian_kl(torch.zeros(1, 1), 2 * torch.ones(1, 1), torch.zeros(1, 1), torch.ones(1, 1))
    assert a.item() != pytest.approx(b.item())
    # agrees with torch.distributions
    p = torch.distributions.Normal(mu, std)
    q = torch.distributions.Normal(mu + 0.3, std * 1.7)
    np.testing.assert_allclose(
        distill.gaussian_kl(mu, std, mu + 0.3, std * 1.7).numpy(),
        torch.distributions.kl_divergence(p, q).sum(-1).numpy(),
        rtol=1e-5,
    )


def test_kl_noise_floor_monte_carlo():
    """The closed-form floor matches a simulation of K-sample targets around the truth."""
    rng = np.random.default_rng(0)
    K, draws = 10, 200_000
    x = rng.normal(size=(draws, K))
    mu_hat, sigma_hat = x.mean(1), x.std(1)
    q = math.sqrt((K - 3) / K)  # the optimal prediction's std (truth N(0, 1))
    kl = np.log(sigma_hat / q) + (q**2 + mu_hat**2) / (2 * sigma_hat**2) - 0.5
    assert distill.kl_noise_floor(K, 1) == pytest.approx(kl.mean(), rel=0.02)
    assert distill.kl_noise_floor(K, 6) == pytest.approx(6 * distill.kl_noise_floor(K, 1))
    assert distill.kl_noise_floor(100, 1) < distill.kl_noise_floor(10, 1) / 8
    with pytest.raises(ValueError, match=r"collect\.K"):
        distill.kl_noise_floor(3, 6)


def test_skillnet_forward_sample_and_rebuild():
    torch.manual_seed(0)
    net = distill.SkillNet(obs_dim=17, n_skills=3, act_dim=6, hidden_sizes=(32, 16))
    net.set_normalisation(torch.randn(17), torch.rand(17) + 0.5, torch.randn(3, 6), torch.rand(3, 6) + 0.1)
    obs = torch.randn(8, 17)
    onehot = torch.eye(3)[[0, 1, 2, 0, 1, 2, 0, 1]]
    mean, std = net(obs, onehot)
    assert mean.shape == std.shape == (8, 6) and torch.all(std > 0)
    # the output map: mean = out_mean[z] + out_scale[z] * m, std = out_scale[z] * s
    m, s = net.forward_normalised(obs, onehot)
    torch.testing.assert_close(mean, net.out_mean[[0, 1, 2, 0, 1, 2, 0, 1]] + net.out_scale[[0, 1, 2, 0, 1, 2, 0, 1]] * m)
    torch.testing.assert_close(std, net.out_scale[[0, 1, 2, 0, 1, 2, 0, 1]] * s)
    # sample: deterministic is the mean; sampled draws are seeded and scatter by std
    det = net.sample(obs, 2, deterministic=True)
    torch.testing.assert_close(det, net(obs, torch.eye(3)[[2] * 8])[0])
    a1 = net.sample(obs, 2, generator=torch.Generator().manual_seed(1))
    a2 = net.sample(obs, 2, generator=torch.Generator().manual_seed(1))
    torch.testing.assert_close(a1, a2)
    assert not torch.allclose(a1, det)
    with pytest.raises(ValueError, match="skill"):
        net.sample(obs, 3)
    # rebuilt from config + state dict (buffers included) it is the same function
    clone = distill.SkillNet(**net.config)
    clone.load_state_dict(net.state_dict())
    torch.testing.assert_close(clone(obs, onehot), (mean, std))
    assert net.config == {"obs_dim": 17, "n_skills": 3, "act_dim": 6, "hidden_sizes": [32, 16]}


def test_save_and_load_skill_net(tmp_path):
    torch.manual_seed(1)
    net = distill.SkillNet(obs_dim=5, n_skills=2, act_dim=3, hidden_sizes=(8,))
    net.set_normalisation(torch.randn(5), torch.rand(5) + 0.5, torch.randn(2, 3), torch.rand(2, 3) + 0.1)
    distill.save_skill_net(tmp_path / "skills.pt", net)
    loaded = distill.load_skill_net(tmp_path / "skills.pt")
    assert loaded.config == net.config and not loaded.training
    obs, onehot = torch.randn(4, 5), torch.eye(2)[[0, 1, 1, 0]]
    torch.testing.assert_close(loaded(obs, onehot), net(obs, onehot), rtol=0, atol=0)


def _smooth_targets(N: int = 800, obs_dim: int = 2, seed: int = 0):
    rng = np.random.default_rng(seed)
    S = rng.normal(size=(N, obs_dim)).astype(np.float32)
    u = S @ (rng.normal(size=(obs_dim, 2)) / math.sqrt(obs_dim))
    mu = np.stack(
        [np.stack([np.sin(u[:, 0] + z), 0.4 * np.cos(u[:, 1] * (z + 1)) + 0.2 * u[:, 0], 0.3 * u[:, 0] * u[:, 1]], -1) for z in range(2)]
    )
    sigma = np.stack([0.5 * np.exp(0.3 * np.tanh(u[:, [0]] + z)) * np.ones((1, 3)) for z in range(2)])
    # an arbitrary scale and offset, as ICA leaves them
    return S * 5 + 2, (mu * 40 - 3).astype(np.float32), (sigma * 40).astype(np.float32)


def test_train_distill_reaches_near_zero_kl():
    S, mu, sigma = _smooth_targets()
    net, log = distill.train_distill(
        S, mu, sigma, hidden_sizes=(64, 64), epochs=25, batch_size=64, lr=3e-3, val_fraction=0.2, seed=0
    )
    assert [row["epoch"] for row in log] == list(range(26))
    first, last = log[0], log[-1]
    assert last["val_kl"] < 1e-2 and last["val_kl"] < 0.01 * first["val_kl"]
    assert last["train_kl"] < 1e-2
    # the logged KL is the true one, in the targets' units
    obs = torch.as_tensor(S)
    kl = []
    for z in range(2):
        mean, std = net(obs, torch.eye(2)[[z] * len(S)])
        kl.append(distill.gaussian_kl(mean, std, torch.as_tensor(mu[z]), torch.as_tensor(sigma[z])))
    overall = torch.stack(kl).mean().item()
    best = min(log, key=lambda row: row["val_kl"])  # keep_best: the network of that epoch
    assert overall == pytest.approx(0.8 * best["train_kl"] + 0.2 * best["val_kl"], rel=0.05)


def test_train_distill_deterministic_and_validated():
    S, mu, sigma = _smooth_targets(N=200)
    kw = dict(hidden_sizes=(16,), epochs=2, batch_size=32, lr=1e-3, val_fraction=0.25, seed=3)
    net1, log1 = distill.train_distill(S, mu, sigma, **kw)
    net2, log2 = distill.train_distill(S, mu, sigma, **kw)
    assert log1 == log2
    for a, b in zip(net1.state_dict().values(), net2.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    # keep_best=False returns the last epoch's network, keep_best=True the best validation epoch's
    net_last, _ = distill.train_distill(S, mu, sigma, **kw, keep_best=False)
    best_epoch = min(log1, key=lambda row: row["val_kl"])["epoch"]
    same = all(torch.equal(a, b) for a, b in zip(net1.state_dict().values(), net_last.state_dict().values()))
    assert same == (best_epoch == kw["epochs"])
    _, log3 = distill.train_distill(S, mu, sigma, **{**kw, "seed": 4})
    assert log3 != log1
    with pytest.raises(ValueError, match=r"distill\.val_fraction"):
        distill.train_distill(S, mu, sigma, **{**kw, "val_fraction": 1.0})
    with pytest.raises(ValueError, match=r"distill\.epochs"):
        distill.train_distill(S, mu, sigma, **{**kw, "epochs": 0})


def test_split_by_trajectory_holds_out_whole_trajectories():
    from ist.collect import trajectory_ids
    from ist.distill import split_by_group

    groups = trajectory_ids(6 * 5 * 20, 20)  # 30 trajectories of 20 states
    val, train = split_by_group(groups, 0.2, torch.Generator().manual_seed(0))
    assert len(val) + len(train) == len(groups) and len(set(val.tolist()) & set(train.tolist())) == 0
    val_traj, train_traj = set(groups[val.numpy()]), set(groups[train.numpy()])
    assert len(val_traj) == 6 and not val_traj & train_traj  # 20 % of the trajectories, none shared
    assert len(val) == 6 * 20
    with pytest.raises(ValueError, match="whole trajectories"):
        trajectory_ids(101, 20)


def test_skill_net_clips_inputs_and_bounds_actions_to_the_fitted_range():
    from ist.distill import SkillNet

    """Far outside S~ the ReLU net would extrapolate linearly; clipped, its actions stay in Â's range."""
    torch.manual_seed(0)
    net = SkillNet(3, 2, 2, [16])
    net.set_normalisation(torch.zeros(3), torch.ones(3), torch.zeros(2, 2), torch.ones(2, 2))
    onehot = torch.eye(2)[[0, 1]]
    near, far = torch.full((2, 3), 4.0), torch.full((2, 3), 400.0)
    unclipped = net(far, onehot)[0]
    low, high = -0.5 * np.ones((2, 2)), 0.7 * np.ones((2, 2))
    net.set_bounds(5.0, low, high)
    assert torch.equal(net.zscore(far), far)  # the z-score itself is reported unclipped
    clipped = net(far, onehot)[0]
    assert torch.equal(clipped, net(torch.full((2, 3), 5.0), onehot)[0])  # 400 sigma acts like 5 sigma
    assert unclipped.abs().max() > 5 * clipped.abs().max()
    assert torch.all(clipped >= -0.5) and torch.all(clipped <= 0.7)
    g = torch.Generator().manual_seed(0)
    samples = torch.cat([net.sample(near, 1, generator=g) for _ in range(200)])
    assert samples.min() >= -0.5 and samples.max() <= 0.7
    # within range and within +-5 sigma, nothing changes
    inside = torch.zeros(2, 3)
    net2 = SkillNet(3, 2, 2, [16])
    net2.load_state_dict(net.state_dict())
    net2.set_bounds(None, np.full((2, 2), -np.inf), np.full((2, 2), np.inf))
    m1, m2 = net(inside, onehot)[0], net2(inside, onehot)[0]
    assert torch.equal(m1, torch.clamp(m2, -0.5, 0.7))


def test_action_range_is_per_skill_and_dim():
    from ist.distill import action_range

    A = np.zeros((2, 3, 4, 5))
    A[1, 2, 3, 4], A[0, 0, 0, 0] = 9.0, -7.0
    low, high = action_range(A)
    assert low.shape == high.shape == (2, 5) and high[1, 4] == 9.0 and low[0, 0] == -7.0 and high[0, 4] == 0.0
