"""Distilling independent actions into independent skills (paper Sec. 4.3, Eq. 8 and Eq. 9).

For every state s of S~ and independent skill z^, the K independent actions of Eq. 8
give an empirical mean mu_{s,z^} and standard deviation sigma_{s,z^} (:func:`targets`).
A Gaussian policy network pi^_theta(a^|s, z^) (:class:`SkillNet`) is fitted by minimising
the closed-form KL(pi^_theta(.|s, z^) || N(mu_{s,z^}, sigma_{s,z^})) (Eq. 9, the paper's
direction) over states and skills (:func:`train_distill`).
"""

from __future__ import annotations

import copy
import math
from typing import Sequence

import numpy as np
import torch
import torch.nn as nn

SIGMA_EPS = 1e-6
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
UNBOUNDED = float(torch.finfo(torch.float32).max)


def targets(A_hat: np.ndarray, eps: float = SIGMA_EPS) -> tuple[np.ndarray, np.ndarray]:
    """Per-state Gaussian targets of the independent skills.

    Args:
        A_hat: independent actions ``(|Z^|, K, N, n)`` (see :func:`ist.collect.unflatten_all`).
        eps: floor of the standard deviation (absolute, in the units of ``A_hat``), so that
            the KL of Eq. 9 stays finite where the K samples coincide.

    Returns:
        ``(mu, sigma)``, float32, each ``(|Z^|, N, n)``: the mean and the population
        standard deviation (``ddof=0``) of the K actions, ``sigma >= eps``.
    """
    A_hat = np.asarray(A_hat, dtype=np.float64)
    if A_hat.ndim != 4:
        raise ValueError(f"A_hat must have shape (|Z^|, K, N, n), got {A_hat.shape}")
    mu = A_hat.mean(axis=1)
    sigma = np.maximum(A_hat.std(axis=1), eps)
    return mu.astype(np.float32), sigma.astype(np.float32)


def action_range(A_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per skill and action dim, the smallest and largest independent action: each ``(|Z^|, n)``."""
    A_hat = np.asarray(A_hat)
    return A_hat.min(axis=(1, 2)).astype(np.float32), A_hat.max(axis=(1, 2)).astype(np.float32)


def gaussian_kl(mu_p: torch.Tensor, std_p: torch.Tensor, mu_q: torch.Tensor, std_q: torch.Tensor) -> torch.Tensor:
    """Closed-form KL(N(mu_p, diag std_p^2) || N(mu_q, diag std_q^2)), summed over the last dim.

    Per dimension: ``log(std_q / std_p) + (std_p^2 + (mu_p - mu_q)^2) / (2 std_q^2) - 1/2``.
    Returns one value per sample (shape ``mu_p.shape[:-1]``).
    """
    var_ratio = (std_p / std_q) ** 2
    kl = 0.5 * (var_ratio + ((mu_p - mu_q) / std_q) ** 2 - 1.0 - torch.log(var_ratio))
    return kl.sum(dim=-1)


def kl_noise_floor(K: int, act_dim: int) -> float:
    """The lowest expected held-out KL of Eq. 9 when the targets are K-sample estimates.

    ``mu`` and ``sigma`` of :func:`targets` are estimates from K samples, so even a network
    that knows the true action distribution N(m, s^2) at every state cannot reach KL 0
    on states it was not fitted to: the targets scatter around the truth. For Gaussian
    actions, ``mu_hat = m + s chi_1 / sqrt(K)`` and ``sigma_hat^2 = s^2 chi^2_{K-1} / K``
    (independent, ``ddof=0``); the prediction minimising E[KL(N(m, q^2) || N(mu_hat,
    sigma_hat^2))] is ``q^2 = 1 / E[1 / sigma_hat^2] = s^2 (K - 3) / K``, and the minimum is,
    per action dim,

        (psi((K - 1) / 2) + log 2 - log K) / 2 - log((K - 3) / K) / 2 + 1 / (2 (K - 3)),

    independent of m and s (psi: digamma). Summed over ``act_dim``: about 0.14 nats a dim
    at K = 10, 0.013 at K = 100, so with the paper's K a validation KL near this value,
    not near 0, is the sign of a fully fitted network. Needs K > 3 (the expectation is
    infinite otherwise).
    """
    if K <= 3:
        raise ValueError(f"collect.K must be > 3 for a finite KL noise floor, got {K}")
    from scipy.special import digamma

    per_dim = 0.5 * (digamma((K - 1) / 2) + math.log(2.0) - math.log(K)) - 0.5 * math.log((K - 3) / K) + 0.5 / (K - 3)
    return float(act_dim * per_dim)


class SkillNet(nn.Module):
    """Independent skills pi^_theta(a^|s, z^): a diagonal Gaussian on the source observation and one-hot z^.

    The input ``[(obs - obs_mean) / obs_std, onehot]`` goes through an MLP (ReLU hidden
    layers) to a raw mean ``m`` and a raw log-std ``l`` (clamped to
    ``[LOG_STD_MIN, LOG_STD_MAX]``); the outputs are rescaled per skill and action dim:

        mean = out_mean[z^] + out_scale[z^] * m,   std = out_scale[z^] * exp(l),

    so the network learns unit-scale targets whatever scale ICA gave the independent
    actions. ``obs_mean``, ``obs_std``, ``out_mean``, ``out_scale`` are buffers (saved in
    the state dict); ``config`` rebuilds the module: ``SkillNet(**config)``.

    Outside the states it was fitted on, a ReLU network extrapolates linearly: on the target
    envs (a platform, a staircase, running fast) the standardised inputs land many standard
    deviations out and the actions many times their fitted range. Two bounds keep the skills
    where they were fitted: the standardised input is clipped to ``±input_clip`` (buffer,
    ``distill.input_clip``; inf = off), and :meth:`bound` clips actions to ``[out_low,
    out_high]``, the range of the independent actions A^ seen in distillation (the mean of
    :meth:`forward` is bounded too; samples are bounded by whoever draws them).
    """

    def __init__(self, obs_dim: int, n_skills: int, act_dim: int, hidden_sizes: Sequence[int] = (256, 256)):
        super().__init__()
        self.config = {
            "obs_dim": int(obs_dim),
            "n_skills": int(n_skills),
            "act_dim": int(act_dim),
            "hidden_sizes": [int(h) for h in hidden_sizes],
        }
        layers: list[nn.Module] = []
        width = obs_dim + n_skills
        for h in hidden_sizes:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        self.body = nn.Sequential(*layers)
        self.head = nn.Linear(width, 2 * act_dim)
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))
        self.register_buffer("out_mean", torch.zeros(n_skills, act_dim))
        self.register_buffer("out_scale", torch.ones(n_skills, act_dim))
        self.register_buffer("input_clip", torch.tensor(math.inf))
        # "unbounded" is the largest float, not inf: bound() selects a skill's row by a product with the one-hot
        self.register_buffer("out_low", torch.full((n_skills, act_dim), -UNBOUNDED))
        self.register_buffer("out_high", torch.full((n_skills, act_dim), UNBOUNDED))

    @property
    def n_skills(self) -> int:
        return self.config["n_skills"]

    def set_normalisation(
        self, obs_mean: torch.Tensor, obs_std: torch.Tensor, out_mean: torch.Tensor, out_scale: torch.Tensor
    ) -> None:
        """Set the input (``(obs_dim,)``) and output (``(n_skills, act_dim)``) normalisation buffers."""
        self.obs_mean.copy_(torch.as_tensor(obs_mean, dtype=torch.float32))
        self.obs_std.copy_(torch.as_tensor(obs_std, dtype=torch.float32))
        self.out_mean.copy_(torch.as_tensor(out_mean, dtype=torch.float32))
        self.out_scale.copy_(torch.as_tensor(out_scale, dtype=torch.float32))

    def set_bounds(self, input_clip: float | None, out_low: np.ndarray, out_high: np.ndarray) -> None:
        """Clip standardised inputs to ``±input_clip`` (None: never) and actions to ``[out_low, out_high]``."""
        self.input_clip.fill_(math.inf if input_clip is None else float(input_clip))
        self.out_low.copy_(torch.as_tensor(out_low, dtype=torch.float32).clamp(-UNBOUNDED, UNBOUNDED))
        self.out_high.copy_(torch.as_tensor(out_high, dtype=torch.float32).clamp(-UNBOUNDED, UNBOUNDED))

    def zscore(self, obs: torch.Tensor) -> torch.Tensor:
        """The standardised observation, before clipping (how far out of S~ a state lies)."""
        return (obs - self.obs_mean) / self.obs_std

    def bound(self, action: torch.Tensor, onehot: torch.Tensor) -> torch.Tensor:
        """Actions clipped, per skill and dim, to the range of the independent actions seen in distillation."""
        return torch.maximum(torch.minimum(action, onehot @ self.out_high), onehot @ self.out_low)

    def forward_normalised(self, obs: torch.Tensor, onehot: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std in output-normalised units (before the ``out_mean``/``out_scale`` map)."""
        z = self.zscore(obs).clamp(-self.input_clip, self.input_clip)
        x = torch.cat([z, onehot], dim=-1)
        m, log_std = self.head(self.body(x)).chunk(2, dim=-1)
        return m, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()

    def forward(self, obs: torch.Tensor, onehot: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``obs`` ``(B, obs_dim)``, ``onehot`` ``(B, n_skills)`` -> Gaussian ``(mean, std)``, each ``(B, act_dim)``."""
        m, s = self.forward_normalised(obs, onehot)
        scale = onehot @ self.out_scale
        return self.bound(onehot @ self.out_mean + scale * m, onehot), scale * s

    def sample(
        self,
        obs: torch.Tensor,
        skill: int,
        generator: torch.Generator | None = None,
        deterministic: bool = False,
    ) -> torch.Tensor:
        """Independent actions of skill ``skill`` at ``obs`` ``(B, obs_dim)`` -> ``(B, act_dim)``.

        ``deterministic=True`` returns the mean; otherwise a sample drawn with ``generator``.
        """
        if not 0 <= skill < self.n_skills:
            raise ValueError(f"skill must be in [0, {self.n_skills}), got {skill}")
        obs = torch.as_tensor(obs, dtype=torch.float32)
        onehot = torch.zeros(obs.shape[0], self.n_skills, dtype=obs.dtype, device=obs.device)
        onehot[:, skill] = 1.0
        mean, std = self(obs, onehot)
        if deterministic:
            return mean
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
        return self.bound(mean + std * noise, onehot)


def split_by_group(groups: np.ndarray, val_fraction: float, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """(validation, training) state indices: a seeded ``val_fraction`` of the groups (at least one) is held out."""
    ids, inverse = np.unique(groups, return_inverse=True)
    n_val = max(1, int(round(val_fraction * len(ids))))
    if n_val >= len(ids):
        raise ValueError(f"distill.val_fraction={val_fraction} leaves no training trajectory out of {len(ids)}")
    held_out = np.zeros(len(ids), dtype=bool)
    held_out[torch.randperm(len(ids), generator=generator)[:n_val].numpy()] = True
    mask = torch.from_numpy(held_out[inverse])
    return torch.nonzero(mask).squeeze(1), torch.nonzero(~mask).squeeze(1)


def _mean_kl(net: SkillNet, obs: torch.Tensor, mu_n: torch.Tensor, sigma_n: torch.Tensor, batch: int = 8192) -> float:
    """Mean KL over all (state, skill) pairs; ``mu_n``/``sigma_n`` are ``(N, |Z^|, n)`` normalised targets."""
    n_skills = net.n_skills
    eye = torch.eye(n_skills)
    total = 0.0
    with torch.no_grad():
        for start in range(0, obs.shape[0], batch):
            o = obs[start : start + batch]
            b = o.shape[0]
            m, s = net.forward_normalised(o.repeat_interleave(n_skills, 0), eye.repeat(b, 1))
            kl = gaussian_kl(m, s, mu_n[start : start + b].reshape(b * n_skills, -1), sigma_n[start : start + b].reshape(b * n_skills, -1))
            total += kl.double().sum().item()
    return total / (obs.shape[0] * n_skills)


def train_distill(
    states: np.ndarray,
    mu: np.ndarray,
    sigma: np.ndarray,
    *,
    hidden_sizes: Sequence[int] = (256, 256),
    epochs: int = 50,
    batch_size: int = 256,
    lr: float = 1e-3,
    val_fraction: float = 0.1,
    groups: np.ndarray | None = None,
    input_clip: float | None = None,
    action_range: tuple[np.ndarray, np.ndarray] | None = None,
    seed: int = 0,
    progress: str | None = None,
    keep_best: bool = True,
) -> tuple[SkillNet, list[dict]]:
    """Fit a :class:`SkillNet` to the Gaussian targets by minimising Eq. 9's KL(pi^_theta || N(mu, sigma)).

    The states are split once (seeded) into a training and a validation part
    (``val_fraction`` of the states, at least one); every (state, skill) pair of the
    training part is one sample. With ``groups`` (one id a state: the trajectory it came
    from) the split is by group, so no validation state shares a trajectory with a training
    state and the validation KL measures states the network has not seen nor their neighbours. Adam with a cosine learning-rate decay from ``lr`` to
    ``lr / 100`` over ``epochs``. The KL is computed in output-normalised units (targets
    minus ``out_mean``, divided by ``out_scale``): KL is invariant under this per-dim
    affine map, so the logged values are the true KL, in nats per (state, skill), summed
    over action dims.

    With targets estimated from K samples the validation KL cannot go below
    :func:`kl_noise_floor` (about 0.84 nats for K = 10, 6 action dims) and the network
    starts to fit the targets' sampling noise after a few dozen epochs on realistic data;
    ``keep_best`` then returns the parameters of the epoch with the lowest validation KL.

    Args:
        states: ``(N, obs_dim)`` observations of S~.
        mu, sigma: ``(|Z^|, N, n)`` targets from :func:`targets`.
        hidden_sizes, epochs, batch_size, lr, val_fraction, seed: ``distill.*`` params.
        groups: ``(N,)`` trajectory ids of the states (``data/collect``'s ``traj_ids``), or None.
        input_clip: ``distill.input_clip``, see :class:`SkillNet` (None: no clipping).
        action_range: ``(low, high)``, each ``(|Z^|, n)``: the range of the independent actions
            (:func:`action_range`), to which the skills' actions are bounded; None: unbounded.
        progress: a tqdm description to show a progress bar with the losses, or None.
        keep_best: return the network of the epoch with the lowest ``val_kl`` (else the last).

    Returns:
        The trained network (eval mode, on the CPU) and the log: one row per epoch,
        ``{"epoch", "train_kl", "val_kl", "lr"}``, with row 0 at initialisation.
        ``log[-1]`` is the last epoch; the returned network is that of
        ``min(log, key=lambda r: r["val_kl"])`` when ``keep_best``.
    """
    states = np.asarray(states, dtype=np.float32)
    mu = np.asarray(mu, dtype=np.float32)
    sigma = np.asarray(sigma, dtype=np.float32)
    if states.ndim != 2 or mu.ndim != 3 or mu.shape != sigma.shape or mu.shape[1] != states.shape[0]:
        raise ValueError(
            f"states must be (N, obs_dim) and mu, sigma (|Z^|, N, n); got {states.shape}, {mu.shape}, {sigma.shape}"
        )
    if not 0.0 < val_fraction < 1.0:
        raise ValueError(f"distill.val_fraction must be in (0, 1), got {val_fraction!r}")
    for key, value in (("distill.epochs", epochs), ("distill.batch_size", batch_size)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{key} must be a positive int, got {value!r}")
    if not lr > 0:
        raise ValueError(f"distill.lr must be > 0, got {lr!r}")
    if np.any(sigma <= 0):
        raise ValueError("sigma must be > 0 everywhere (floor it with ist.distill.targets)")

    n_skills, N, act_dim = mu.shape
    gen = torch.Generator().manual_seed(seed)
    val_idx, train_idx = split_by_group(np.arange(N) if groups is None else np.asarray(groups), val_fraction, gen)

    obs = torch.from_numpy(states)
    mu_t = torch.from_numpy(mu).permute(1, 0, 2)  # (N, |Z^|, n)
    sigma_t = torch.from_numpy(sigma).permute(1, 0, 2)

    # normalisation from the training states only
    tr_obs, tr_mu, tr_sigma = obs[train_idx], mu_t[train_idx], sigma_t[train_idx]
    obs_mean, obs_std = tr_obs.mean(0), tr_obs.std(0, unbiased=False).clamp_min(1e-6)
    out_mean = tr_mu.mean(0)  # (|Z^|, n)
    # total std of the independent action per skill and dim: spread of the means plus the mean variance
    out_scale = (tr_mu.var(0, unbiased=False) + (tr_sigma**2).mean(0)).sqrt().clamp_min(SIGMA_EPS)
    mu_n = (mu_t - out_mean) / out_scale
    sigma_n = sigma_t / out_scale

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = SkillNet(states.shape[1], n_skills, act_dim, hidden_sizes)
    net.set_normalisation(obs_mean, obs_std, out_mean, out_scale)
    low, high = action_range if action_range is not None else (np.full(mu.shape[::2], -np.inf), np.full(mu.shape[::2], np.inf))
    net.set_bounds(input_clip, low, high)

    opt = torch.optim.Adam(net.parameters(), lr=lr)
    pairs_per_epoch = len(train_idx) * n_skills
    steps_per_epoch = math.ceil(pairs_per_epoch / batch_size)
    total_steps = epochs * steps_per_epoch
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda step: 0.01 + 0.99 * 0.5 * (1.0 + math.cos(math.pi * min(step, total_steps) / total_steps))
    )
    eye = torch.eye(n_skills)

    def evaluate(idx: torch.Tensor) -> float:
        return _mean_kl(net, obs[idx], mu_n[idx], sigma_n[idx])

    log = [{"epoch": 0, "train_kl": evaluate(train_idx), "val_kl": evaluate(val_idx), "lr": lr}]
    best_val, best_state = log[0]["val_kl"], copy.deepcopy(net.state_dict())
    bar = None
    if progress is not None:
        from tqdm import tqdm

        bar = tqdm(total=epochs, desc=progress)
    net.train()
    for epoch in range(1, epochs + 1):
        order = torch.randperm(pairs_per_epoch, generator=gen)
        for start in range(0, pairs_per_epoch, batch_size):
            pair = order[start : start + batch_size]
            state = train_idx[pair // n_skills]
            skill = pair % n_skills
            m, s = net.forward_normalised(obs[state], eye[skill])
            loss = gaussian_kl(m, s, mu_n[state, skill], sigma_n[state, skill]).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
        row = {"epoch": epoch, "train_kl": evaluate(train_idx), "val_kl": evaluate(val_idx), "lr": opt.param_groups[0]["lr"]}
        log.append(row)
        if row["val_kl"] < best_val:
            best_val, best_state = row["val_kl"], copy.deepcopy(net.state_dict())
        if bar is not None:
            bar.update(1)
            bar.set_postfix(train_kl=f"{row['train_kl']:.3g}", val_kl=f"{row['val_kl']:.3g}")
    if bar is not None:
        bar.close()
    if keep_best:
        net.load_state_dict(best_state)
    net.eval()
    return net, log


def save_skill_net(path, net: SkillNet):
    """Save ``{"config", "state_dict"}`` of a :class:`SkillNet` atomically (see :func:`load_skill_net`)."""
    from ist.io import save_torch

    state = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    return save_torch(path, {"config": dict(net.config), "state_dict": state})


def load_skill_net(path, device: str | torch.device = "cpu") -> SkillNet:
    """Rebuild a :class:`SkillNet` saved by :func:`save_skill_net` (``SkillNet(**config)``), in eval mode."""
    from ist.io import load_torch

    ckpt = load_torch(path, map_location="cpu")
    net = SkillNet(**ckpt["config"])
    net.load_state_dict(ckpt["state_dict"])
    return net.to(device).eval()
