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
    assert net.config == {"obs_dim": 17, "n_skills": 3, "act_dim": 6, "hidden_sizes": [32, 16], "per_skill_head": False}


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
    net, log, metrics = distill.train_distill(
        S, mu, sigma, hidden_sizes=(64, 64), epochs=25, batch_size=64, lr=3e-3, val_fraction=0.2, test_fraction=0.1,
        seed=0
    )
    assert [row["epoch"] for row in log] == list(range(26))
    first, last = log[0], log[-1]
    assert last["val_kl"] < 1e-2 and last["val_kl"] < 0.01 * first["val_kl"]
    assert last["train_kl"] < 1e-2 and metrics["test_kl"] < 0.1 and metrics["test_nmse"] < 0.1
    assert (metrics["n_train"], metrics["n_val"], metrics["n_test"]) == (560, 160, 80)
    # the logged KL is the true one, in the targets' units
    obs = torch.as_tensor(S)
    kl = []
    for z in range(2):
        mean, std = net(obs, torch.eye(2)[[z] * len(S)])
        kl.append(distill.gaussian_kl(mean, std, torch.as_tensor(mu[z]), torch.as_tensor(sigma[z])))
    overall = torch.stack(kl).mean().item()
    assert overall == pytest.approx((560 * metrics["train_kl"] + 160 * metrics["val_kl"] + 80 * metrics["test_kl"]) / 800,
                                    rel=0.05)
    best = min(log, key=lambda row: row["val_kl"])  # keep_best: the network of that epoch
    assert metrics["best_epoch"] == best["epoch"] and metrics["val_kl"] == pytest.approx(best["val_kl"], rel=1e-6)


def test_train_distill_deterministic_and_validated():
    S, mu, sigma = _smooth_targets(N=200)
    kw = dict(hidden_sizes=(16,), epochs=2, batch_size=32, lr=1e-3, val_fraction=0.25, seed=3)
    net1, log1, m1 = distill.train_distill(S, mu, sigma, **kw)
    net2, log2, m2 = distill.train_distill(S, mu, sigma, **kw)
    assert log1 == log2 and m1 == m2
    for a, b in zip(net1.state_dict().values(), net2.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    # keep_best=False returns the last epoch's network, keep_best=True the best validation epoch's
    net_last, _, m_last = distill.train_distill(S, mu, sigma, **kw, keep_best=False)
    assert m_last["best_epoch"] == kw["epochs"]
    best_epoch = min(log1, key=lambda row: row["val_kl"])["epoch"]
    same = all(torch.equal(a, b) for a, b in zip(net1.state_dict().values(), net_last.state_dict().values(), strict=True))
    assert same == (best_epoch == kw["epochs"])
    _, log3, _ = distill.train_distill(S, mu, sigma, **{**kw, "seed": 4})
    assert log3 != log1
    with pytest.raises(ValueError, match=r"distill\.val_fraction"):
        distill.train_distill(S, mu, sigma, **{**kw, "val_fraction": 1.0})
    with pytest.raises(ValueError, match=r"distill\.test_fraction"):
        distill.train_distill(S, mu, sigma, **{**kw, "test_fraction": 0.0})
    with pytest.raises(ValueError, match=r"leave none to train on"):
        distill.train_distill(S, mu, sigma, **{**kw, "val_fraction": 0.5, "test_fraction": 0.5})
    with pytest.raises(ValueError, match=r"distill\.sigma_floor"):
        distill.train_distill(S, mu, sigma, **{**kw, "sigma_floor": 1.0})
    with pytest.raises(ValueError, match=r"distill\.epochs"):
        distill.train_distill(S, mu, sigma, **{**kw, "epochs": 0})


def test_three_way_split_holds_out_whole_trajectories():
    from ist.collect import trajectory_ids
    from ist.distill import split_trajectories

    groups = trajectory_ids(6 * 5 * 20, 20)  # 30 trajectories of 20 states
    parts = split_trajectories(groups, 0.2, 0.1, torch.Generator().manual_seed(0))
    train, val, test = (set(parts[k].tolist()) for k in ("train", "val", "test"))
    assert not train & val and not train & test and not val & test  # disjoint
    assert train | val | test == set(range(len(groups)))  # and cover every state
    trajs = {k: set(groups[parts[k].numpy()]) for k in parts}
    assert not trajs["train"] & trajs["val"] and not trajs["train"] & trajs["test"] and not trajs["val"] & trajs["test"]
    assert (len(trajs["val"]), len(trajs["test"]), len(trajs["train"])) == (6, 3, 21)  # 20 %, 10 %, the rest
    assert (len(val), len(test)) == (6 * 20, 3 * 20)  # whole trajectories
    again = split_trajectories(groups, 0.2, 0.1, torch.Generator().manual_seed(0))
    assert all(torch.equal(parts[k], again[k]) for k in parts)  # seeded
    tiny = split_trajectories(trajectory_ids(3 * 20, 20), 0.01, 0.01, torch.Generator().manual_seed(0))
    assert [len(tiny[k]) for k in ("train", "val", "test")] == [20, 20, 20]  # at least one trajectory each
    with pytest.raises(ValueError, match="leave none to train on"):
        split_trajectories(trajectory_ids(2 * 20, 20), 0.1, 0.1, torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match="whole trajectories"):
        trajectory_ids(101, 20)


def test_normalised_mse_known_values():
    rng = np.random.default_rng(0)
    mu = rng.normal(size=(50, 3, 2)) * np.array([1.0, 10.0])  # dims of different scales
    np.testing.assert_allclose(distill.normalised_mse(mu, mu), 0.0)  # a perfect predictor
    const = np.broadcast_to(mu.mean(axis=0), mu.shape)
    np.testing.assert_allclose(distill.normalised_mse(const, mu), 1.0)  # the mean of mu over the states
    half = mu + 0.5 * (const - mu)  # halfway to the mean: a quarter of the variance left
    np.testing.assert_allclose(distill.normalised_mse(half, mu), 0.25)
    assert distill.normalised_mse(torch.as_tensor(half), torch.as_tensor(mu)).shape == (3, 2)
    # invariant under a per-(skill, dim) affine map of both
    a, b = rng.uniform(0.5, 2, size=(3, 2)), rng.normal(size=(3, 2))
    np.testing.assert_allclose(distill.normalised_mse(a * half + b, a * mu + b), 0.25)
    with pytest.raises(ValueError, match="both be"):
        distill.normalised_mse(mu[:, :, 0], mu[:, :, 0])


def test_best_epoch_is_picked_on_validation_not_test():
    """Test targets that move away as the net fits the rest: the chosen epoch is validation's, not test's best."""
    from ist.distill import split_trajectories

    S, mu, sigma = _smooth_targets(N=400)
    groups = np.arange(400) // 10  # 40 trajectories of 10 states
    test = split_trajectories(groups, 0.2, 0.2, torch.Generator().manual_seed(5))["test"].numpy()
    mu = mu.copy()
    mu[:, test] = 2 * mu[:, test].mean() - mu[:, test]  # mirrored: fitting the others moves away from these
    _, log, metrics = distill.train_distill(S, mu, sigma, hidden_sizes=(32,), epochs=8, batch_size=32, lr=3e-3,
                                            val_fraction=0.2, test_fraction=0.2, groups=groups, seed=5)
    by_val = min(log, key=lambda r: r["val_kl"])["epoch"]
    by_test = min(log, key=lambda r: r["test_kl"])["epoch"]
    assert by_val != by_test  # the two splits disagree here
    assert metrics["best_epoch"] == by_val
    assert metrics["test_kl"] == pytest.approx(log[by_val]["test_kl"], rel=1e-6)  # reported at validation's epoch
    assert metrics["test_kl"] > log[by_test]["test_kl"]


def test_per_skill_head_shapes_and_consistency():
    torch.manual_seed(0)
    net = distill.SkillNet(obs_dim=5, n_skills=3, act_dim=4, hidden_sizes=(16, 8), per_skill_head=True)
    assert net.body[0].in_features == 5 and net.head.out_features == 3 * 2 * 4  # no one-hot input; 3 heads
    one = distill.SkillNet(obs_dim=5, n_skills=3, act_dim=4, hidden_sizes=(16, 8))
    assert one.body[0].in_features == 8 and one.head.out_features == 2 * 4
    obs = torch.randn(7, 5)
    for n in (net, one):
        m_all, s_all = n.all_skills_normalised(obs)
        assert m_all.shape == s_all.shape == (7, 3, 4)
        for z in range(3):
            m, s = n.forward_normalised(obs, torch.eye(3)[[z] * 7])
            torch.testing.assert_close(m, m_all[:, z])
            torch.testing.assert_close(s, s_all[:, z])
        mean, std = n(obs, torch.eye(3)[[0, 1, 2, 0, 1, 2, 0]])
        assert mean.shape == std.shape == (7, 4)
    # each skill's output depends only on its own head
    before = net.all_skills_normalised(obs)[0]
    with torch.no_grad():
        net.head.weight[:8] += 1.0  # skill 0's rows (mean and log-std)
    after = net.all_skills_normalised(obs)[0]
    assert not torch.allclose(before[:, 0], after[:, 0]) and torch.equal(before[:, 1:], after[:, 1:])
    clone = distill.SkillNet(**net.config)
    clone.load_state_dict(net.state_dict())
    torch.testing.assert_close(clone(obs, torch.eye(3)[[1] * 7]), net(obs, torch.eye(3)[[1] * 7]))
    S, mu, sigma = _smooth_targets(N=200)
    trained, log, metrics = distill.train_distill(S, mu, sigma, hidden_sizes=(16,), epochs=2, batch_size=16,
                                                  per_skill_head=True, seed=0)
    assert trained.config["per_skill_head"] and log[-1]["train_kl"] < log[0]["train_kl"]


def test_sigma_floor_is_relative_to_each_skills_scale():
    S, mu, sigma = _smooth_targets(N=200)
    sigma = sigma.copy()
    sigma[0] *= 1e-4  # skill 0's targets almost deterministic: its KL is dominated by 1 / sigma^2
    kw = dict(hidden_sizes=(16,), epochs=1, batch_size=32, seed=0)
    _, log0, _ = distill.train_distill(S, mu, sigma, **kw)
    _, log1, _ = distill.train_distill(S, mu, sigma, **kw, sigma_floor=0.05)
    assert log1[0]["val_kl"] < 0.01 * log0[0]["val_kl"]  # the floor bounds the targets' precision


def test_skill_net_no_longer_clips_inputs_and_bounds_actions_to_the_fitted_range():
    from ist.distill import SkillNet

    """The network's inputs are not clipped (that is the transfer's decision); its actions stay in Â's range."""
    torch.manual_seed(0)
    net = SkillNet(3, 2, 2, [16])
    net.set_normalisation(torch.zeros(3), torch.ones(3), torch.zeros(2, 2), torch.ones(2, 2))
    onehot = torch.eye(2)[[0, 1]]
    near, far = torch.full((2, 3), 4.0), torch.full((2, 3), 400.0)
    assert torch.equal(net.zscore(far), far)
    assert not torch.equal(net(far, onehot)[0], net(torch.full((2, 3), 5.0), onehot)[0])  # 400 sigma is not 5 sigma
    low, high = -0.5 * np.ones((2, 2)), 0.7 * np.ones((2, 2))
    free = net(far, onehot)[0]
    net.set_bounds(low, high)
    bounded = net(far, onehot)[0]
    assert free.abs().max() > 0.7 and torch.all(bounded >= -0.5) and torch.all(bounded <= 0.7)
    torch.testing.assert_close(bounded, free.clamp(-0.5, 0.7))
    g = torch.Generator().manual_seed(0)
    samples = torch.cat([net.sample(near, 1, generator=g) for _ in range(200)])
    assert samples.min() >= -0.5 and samples.max() <= 0.7
    # an old checkpoint's input_clip buffer still loads, and changes nothing
    assert net.input_clip.item() == math.inf
    state = {**net.state_dict(), "input_clip": torch.tensor(5.0)}
    old = SkillNet(3, 2, 2, [16])
    old.load_state_dict(state)
    torch.testing.assert_close(old(far, onehot), net(far, onehot))
    legacy = {k: v for k, v in net.config.items() if k != "per_skill_head"}  # saved before per_skill_head existed
    assert SkillNet(**legacy).config["per_skill_head"] is False


def test_action_range_is_per_skill_and_dim():
    from ist.distill import action_range

    A = np.zeros((2, 3, 4, 5))
    A[1, 2, 3, 4], A[0, 0, 0, 0] = 9.0, -7.0
    low, high = action_range(A)
    assert low.shape == high.shape == (2, 5) and high[1, 4] == 9.0 and low[0, 0] == -7.0 and high[0, 4] == 0.0
