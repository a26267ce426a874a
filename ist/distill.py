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

from ist.bodies import DEFAULT_BODY, body_record, check_body, recorded_body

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
    """Independent skills pi^_theta(a^|s, z^): a diagonal Gaussian on the source observation and the skill.

    The standardised observation ``(obs - obs_mean) / obs_std`` goes through an MLP (ReLU
    hidden layers) to a raw mean ``m`` and a raw log-std ``l`` (clamped to
    ``[LOG_STD_MIN, LOG_STD_MAX]``). Two ways to tell the skills apart:

    * ``per_skill_head=False`` (one head): the one-hot z^ is appended to the input, and one
      output layer gives ``(m, l)`` of the skill asked for.
    * ``per_skill_head=True`` (a head per skill): the MLP body sees the observation only (a
      state representation shared by the skills) and each skill has its own output layer; the
      one-hot selects the skill's head (a one-hot-weighted sum of the heads' outputs), so one
      body pass serves all skills (:meth:`all_skills_normalised`).

    The outputs are rescaled per skill and action dim:

        mean = out_mean[z^] + out_scale[z^] * m,   std = out_scale[z^] * exp(l),

    so the network learns unit-scale targets whatever scale ICA gave the independent
    actions. ``obs_mean``, ``obs_std``, ``out_mean``, ``out_scale`` are buffers (saved in
    the state dict); ``config`` rebuilds the module: ``SkillNet(**config)`` (checkpoints
    saved before ``per_skill_head`` existed rebuild as one head).

    The network does not clip its inputs: outside the states it was fitted on a ReLU network
    extrapolates linearly, and bounding the inputs there is the transfer's decision
    (``ist.transfer``, with :meth:`zscore` and ``obs_mean`` / ``obs_std``). The ``input_clip``
    buffer is kept, always inf and unused, only so that checkpoints saved with it still load.
    :meth:`bound` clips actions to ``[out_low, out_high]``, the range of the independent
    actions A^ seen in distillation (the mean of :meth:`forward` is bounded too; samples are
    bounded by whoever draws them).
    """

    def __init__(self, obs_dim: int, n_skills: int, act_dim: int, hidden_sizes: Sequence[int] = (256, 256),
                 per_skill_head: bool = False):
        super().__init__()
        self.config = {
            "obs_dim": int(obs_dim),
            "n_skills": int(n_skills),
            "act_dim": int(act_dim),
            "hidden_sizes": [int(h) for h in hidden_sizes],
            "per_skill_head": bool(per_skill_head),
        }
        layers: list[nn.Module] = []
        width = obs_dim if per_skill_head else obs_dim + n_skills
        for h in hidden_sizes:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        self.body = nn.Sequential(*layers)
        self.head = nn.Linear(width, (n_skills if per_skill_head else 1) * 2 * act_dim)
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))
        self.register_buffer("out_mean", torch.zeros(n_skills, act_dim))
        self.register_buffer("out_scale", torch.ones(n_skills, act_dim))
        self.register_buffer("input_clip", torch.tensor(math.inf))  # unused; old checkpoints hold it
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

    def set_bounds(self, out_low: np.ndarray, out_high: np.ndarray) -> None:
        """Clip actions, per skill and dim, to ``[out_low, out_high]`` (each ``(n_skills, act_dim)``; ±inf: open)."""
        self.out_low.copy_(torch.as_tensor(out_low, dtype=torch.float32).clamp(-UNBOUNDED, UNBOUNDED))
        self.out_high.copy_(torch.as_tensor(out_high, dtype=torch.float32).clamp(-UNBOUNDED, UNBOUNDED))

    def zscore(self, obs: torch.Tensor) -> torch.Tensor:
        """The standardised observation, the network's input (how far out of S~ a state lies)."""
        return (obs - self.obs_mean) / self.obs_std

    def bound(self, action: torch.Tensor, onehot: torch.Tensor) -> torch.Tensor:
        """Actions clipped, per skill and dim, to the range of the independent actions seen in distillation."""
        return torch.maximum(torch.minimum(action, onehot @ self.out_high), onehot @ self.out_low)

    @staticmethod
    def _gaussian(out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        m, log_std = out.chunk(2, dim=-1)
        return m, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()

    def forward_normalised(self, obs: torch.Tensor, onehot: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std in output-normalised units (before the ``out_mean``/``out_scale`` map), each ``(B, act_dim)``."""
        z = self.zscore(obs)
        if self.config["per_skill_head"]:
            out = self.head(self.body(z)).unflatten(-1, (self.n_skills, -1))  # (B, |Z^|, 2 act_dim)
            return self._gaussian(torch.einsum("bk,bkj->bj", onehot, out))
        return self._gaussian(self.head(self.body(torch.cat([z, onehot], dim=-1))))

    def all_skills_normalised(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std of every skill at ``obs`` ``(B, obs_dim)``, normalised units: each ``(B, |Z^|, act_dim)``."""
        if self.config["per_skill_head"]:
            return self._gaussian(self.head(self.body(self.zscore(obs))).unflatten(-1, (self.n_skills, -1)))
        B, k = obs.shape[0], self.n_skills
        eye = torch.eye(k, dtype=obs.dtype, device=obs.device)
        m, s = self.forward_normalised(obs.repeat_interleave(k, 0), eye.repeat(B, 1))
        return m.unflatten(0, (B, k)), s.unflatten(0, (B, k))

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


def split_trajectories(
    groups: np.ndarray, val_fraction: float, test_fraction: float, generator: torch.Generator
) -> dict[str, torch.Tensor]:
    """A seeded three-way split of the states by whole groups (trajectories): ``{"train", "val", "test"}``.

    ``round(val_fraction * G)`` and ``round(test_fraction * G)`` of the ``G`` groups (each at
    least one) are held out for validation (which picks the epoch) and for test (which is
    reported); the rest train. Returns sorted state indices (int64 tensors); the three parts
    are disjoint, cover every state, and no group has states in two parts.
    """
    for key, f in (("distill.val_fraction", val_fraction), ("distill.test_fraction", test_fraction)):
        if not 0.0 < f < 1.0:
            raise ValueError(f"{key} must be in (0, 1), got {f!r}")
    ids, inverse = np.unique(np.asarray(groups), return_inverse=True)
    n_val = max(1, int(round(val_fraction * len(ids))))
    n_test = max(1, int(round(test_fraction * len(ids))))
    if n_val + n_test >= len(ids):
        raise ValueError(f"distill.val_fraction={val_fraction} and distill.test_fraction={test_fraction} hold out "
                         f"{n_val} + {n_test} of {len(ids)} trajectories and leave none to train on")
    part = np.zeros(len(ids), dtype=np.int64)  # 0 train, 1 val, 2 test
    order = torch.randperm(len(ids), generator=generator).numpy()
    part[order[:n_val]] = 1
    part[order[n_val : n_val + n_test]] = 2
    state_part = torch.from_numpy(part[inverse.reshape(-1)])
    return {name: torch.nonzero(state_part == i).squeeze(1) for i, name in enumerate(("train", "val", "test"))}


def normalised_mse(pred: np.ndarray | torch.Tensor, mu: np.ndarray | torch.Tensor) -> np.ndarray:
    """The normalised squared error of predicted mean actions, per skill and action dim.

    ``pred`` and ``mu`` are ``(N, |Z^|, n)`` (states first). For skill ``z`` and dim ``d``,

        nMSE[z, d] = mean_s (pred[s, z, d] - mu[s, z, d])^2 / var_s(mu[s, z, d]),

    the mean over the N states of the squared error, over the population variance (``ddof=0``)
    of the targets over the same N states: 0 is a perfect prediction, 1 is what predicting
    the constant mean of ``mu`` over those states gives (1 - nMSE is the R^2 of the
    prediction). The usual summary (``test_nmse``) is the plain average of the ``|Z^| x n``
    values, each skill and dim weighted equally whatever its scale. The ratio is invariant
    under a per-(skill, dim) affine map of both, so normalised units give the same value.
    Returns float64 ``(|Z^|, n)``.
    """
    pred, mu = (x.detach().double().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x, dtype=np.float64)
                for x in (pred, mu))
    if pred.shape != mu.shape or pred.ndim != 3:
        raise ValueError(f"pred and mu must both be (N, |Z^|, n), got {pred.shape} and {mu.shape}")
    var = mu.var(axis=0)
    return ((pred - mu) ** 2).mean(axis=0) / np.maximum(var, 1e-300)


def evaluate_split(net: SkillNet, obs: torch.Tensor, mu_n: torch.Tensor, sigma_n: torch.Tensor,
                   batch: int = 8192) -> tuple[float, np.ndarray]:
    """Mean KL (nats per (state, skill), summed over dims) and per-(skill, dim) nMSE on states ``obs``.

    ``mu_n`` / ``sigma_n`` are ``(N, |Z^|, n)`` targets in output-normalised units; the nMSE is
    that of the network's (unbounded) mean, :func:`normalised_mse`.
    """
    total, preds = 0.0, []
    with torch.no_grad():
        for start in range(0, obs.shape[0], batch):
            m, s = net.all_skills_normalised(obs[start : start + batch])
            total += gaussian_kl(m, s, mu_n[start : start + batch], sigma_n[start : start + batch]).double().sum().item()
            preds.append(m)
    return total / (obs.shape[0] * net.n_skills), normalised_mse(torch.cat(preds), mu_n)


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
    test_fraction: float = 0.1,
    groups: np.ndarray | None = None,
    action_range: tuple[np.ndarray, np.ndarray] | None = None,
    per_skill_head: bool = False,
    sigma_floor: float = 0.0,
    train_eval_states: int = 4096,
    seed: int = 0,
    progress: str | None = None,
    keep_best: bool = True,
) -> tuple[SkillNet, list[dict], dict]:
    """Fit a :class:`SkillNet` to the Gaussian targets by minimising Eq. 9's KL(pi^_theta || N(mu, sigma)).

    The states are split once (seeded, :func:`split_trajectories`) into three parts by whole
    ``groups`` (the trajectory of each state; None: every state its own group): training,
    validation (``val_fraction``), which picks the epoch, and test (``test_fraction``), which
    is reported and never used to choose anything. No held-out state shares a trajectory with
    a training state, so the held-out KL measures states the network has not seen nor their
    neighbours.

    A training sample is a (state, skill) pair (one head), or a state with all its skills
    (``per_skill_head``: one body pass serves them); ``batch_size`` samples a step. Adam with
    a cosine learning-rate decay from ``lr`` to ``lr / 100`` over ``epochs``. The KL is
    computed in output-normalised units (targets minus ``out_mean``, divided by ``out_scale``,
    from the training states): KL is invariant under this per-dim affine map, so the logged
    values are the true KL, in nats per (state, skill), summed over action dims.
    ``sigma_floor`` > 0 floors the target std at ``sigma_floor * out_scale`` (per skill and
    dim: a floor relative to each independent action's scale) in training and in every
    reported KL; 0 keeps the targets as :func:`targets` made them.

    With targets estimated from K samples the held-out KL cannot go below
    :func:`kl_noise_floor`; ``keep_best`` returns the parameters of the epoch with the lowest
    validation KL.

    Args:
        states: ``(N, obs_dim)`` observations of S~.
        mu, sigma: ``(|Z^|, N, n)`` targets from :func:`targets`.
        hidden_sizes, epochs, batch_size, lr, val_fraction, test_fraction, per_skill_head,
            sigma_floor, seed: ``distill.*`` params (``seed``: the pipeline's).
        groups: ``(N,)`` trajectory ids of the states (``data/collect``'s ``traj_ids``), or None.
        action_range: ``(low, high)``, each ``(|Z^|, n)``: the range of the independent actions
            (:func:`action_range`), to which the skills' actions are bounded; None: unbounded.
        train_eval_states: the per-epoch ``train_kl`` is measured on a fixed seeded subsample of
            at most this many training states (the full training set costs a third of an
            epoch); the returned metrics' ``train_kl`` is on all of them.
        progress: a tqdm description to show a progress bar with the losses, or None.
        keep_best: return the network of the epoch with the lowest ``val_kl`` (else the last).

    Returns:
        ``(net, log, metrics)``: the trained network (eval mode, on the CPU); one log row per
        epoch, ``{"epoch", "train_kl", "val_kl", "test_kl", "val_nmse", "test_nmse", "lr"}``
        (nMSE: the average over skills and dims of :func:`normalised_mse`), row 0 at
        initialisation; and the flat metrics of the returned network: ``best_epoch`` (the
        epoch of the returned network: lowest ``val_kl`` when ``keep_best``, else the last),
        ``train_kl`` / ``val_kl`` / ``test_kl`` and ``train_nmse`` / ``val_nmse`` /
        ``test_nmse`` on the whole of each part, with ``sigma_floor`` also ``*_kl_unfloored`` (the
        KL to the targets before the floor), ``test_nmse_skill<z>`` (averaged over dims),
        ``n_train`` / ``n_val`` / ``n_test`` states and ``*_trajectories``.
    """
    states = np.asarray(states, dtype=np.float32)
    mu = np.asarray(mu, dtype=np.float32)
    sigma = np.asarray(sigma, dtype=np.float32)
    if states.ndim != 2 or mu.ndim != 3 or mu.shape != sigma.shape or mu.shape[1] != states.shape[0]:
        raise ValueError(
            f"states must be (N, obs_dim) and mu, sigma (|Z^|, N, n); got {states.shape}, {mu.shape}, {sigma.shape}"
        )
    for key, value in (("distill.epochs", epochs), ("distill.batch_size", batch_size)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{key} must be a positive int, got {value!r}")
    if not lr > 0:
        raise ValueError(f"distill.lr must be > 0, got {lr!r}")
    if not (isinstance(sigma_floor, (int, float)) and 0.0 <= sigma_floor < 1.0):
        raise ValueError(f"distill.sigma_floor must be a number in [0, 1), got {sigma_floor!r}")
    if np.any(sigma <= 0):
        raise ValueError("sigma must be > 0 everywhere (floor it with ist.distill.targets)")

    n_skills, N, act_dim = mu.shape
    gen = torch.Generator().manual_seed(seed)
    group_ids = np.arange(N) if groups is None else np.asarray(groups)
    parts = split_trajectories(group_ids, val_fraction, test_fraction, gen)
    train_idx = parts["train"]

    obs = torch.from_numpy(states)
    mu_t = torch.from_numpy(mu).permute(1, 0, 2)  # (N, |Z^|, n)
    sigma_t = torch.from_numpy(sigma).permute(1, 0, 2)

    # normalisation from the training states only
    tr_obs, tr_mu, tr_sigma = obs[train_idx], mu_t[train_idx], sigma_t[train_idx]
    obs_mean, obs_std = tr_obs.mean(0), tr_obs.std(0, unbiased=False).clamp_min(1e-6)
    out_mean = tr_mu.mean(0)  # (|Z^|, n)
    # total std of the independent action per skill and dim: spread of the means plus the mean variance
    out_scale = (tr_mu.var(0, unbiased=False) + (tr_sigma**2).mean(0)).sqrt().clamp_min(SIGMA_EPS)
    mu_n = ((mu_t - out_mean) / out_scale).contiguous()
    sigma_raw_n = (sigma_t / out_scale).contiguous()
    sigma_n = sigma_raw_n.clamp_min(float(sigma_floor)) if sigma_floor > 0 else sigma_raw_n

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = SkillNet(states.shape[1], n_skills, act_dim, hidden_sizes, per_skill_head=per_skill_head)
    net.set_normalisation(obs_mean, obs_std, out_mean, out_scale)
    low, high = action_range if action_range is not None else (np.full(mu.shape[::2], -np.inf), np.full(mu.shape[::2], np.inf))
    net.set_bounds(low, high)

    opt = torch.optim.Adam(net.parameters(), lr=lr)
    # a sample: a (state, skill) pair, or with a head per skill a state and all its skills
    samples_per_epoch = len(train_idx) * (1 if per_skill_head else n_skills)
    steps_per_epoch = math.ceil(samples_per_epoch / batch_size)
    total_steps = epochs * steps_per_epoch
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda step: 0.01 + 0.99 * 0.5 * (1.0 + math.cos(math.pi * min(step, total_steps) / total_steps))
    )
    eye = torch.eye(n_skills)
    eval_gen = torch.Generator().manual_seed(seed + 1)
    train_eval = train_idx[torch.randperm(len(train_idx), generator=eval_gen)[:train_eval_states].sort().values]
    held = {name: (obs[parts[name]], mu_n[parts[name]], sigma_n[parts[name]]) for name in ("val", "test")}
    held["train_eval"] = (obs[train_eval], mu_n[train_eval], sigma_n[train_eval])

    def log_row(epoch: int) -> dict:
        net.eval()
        row: dict = {"epoch": epoch}
        row["train_kl"] = evaluate_split(net, *held["train_eval"])[0]
        for name in ("val", "test"):
            kl, nmse = evaluate_split(net, *held[name])
            row[f"{name}_kl"], row[f"{name}_nmse"] = kl, float(nmse.mean())
        row["lr"] = opt.param_groups[0]["lr"]
        net.train()
        return row

    log = [log_row(0)]
    best_row, best_state = log[0], copy.deepcopy(net.state_dict())
    bar = None
    if progress is not None:
        from tqdm import tqdm

        bar = tqdm(total=epochs, desc=progress)
    net.train()
    for epoch in range(1, epochs + 1):
        order = torch.randperm(samples_per_epoch, generator=gen)
        for start in range(0, samples_per_epoch, batch_size):
            sample = order[start : start + batch_size]
            if per_skill_head:
                state = train_idx[sample]
                m, s = net.all_skills_normalised(obs[state])
                loss = gaussian_kl(m, s, mu_n[state], sigma_n[state]).mean()
            else:
                state, skill = train_idx[sample // n_skills], sample % n_skills
                m, s = net.forward_normalised(obs[state], eye[skill])
                loss = gaussian_kl(m, s, mu_n[state, skill], sigma_n[state, skill]).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
        row = log_row(epoch)
        log.append(row)
        if row["val_kl"] < best_row["val_kl"]:
            best_row, best_state = row, copy.deepcopy(net.state_dict())
        if bar is not None:
            bar.update(1)
            bar.set_postfix(train_kl=f"{row['train_kl']:.3g}", val_kl=f"{row['val_kl']:.3g}")
    if bar is not None:
        bar.close()
    if keep_best:
        net.load_state_dict(best_state)
    else:
        best_row = log[-1]
    net.eval()
    metrics: dict = {"best_epoch": int(best_row["epoch"])}
    for name in ("train", "val", "test"):
        idx = parts[name]
        kl, nmse = evaluate_split(net, obs[idx], mu_n[idx], sigma_n[idx])
        metrics[f"{name}_kl"], metrics[f"{name}_nmse"] = kl, float(nmse.mean())
        if sigma_floor > 0:  # the same network against the targets as they were, before the floor
            metrics[f"{name}_kl_unfloored"] = evaluate_split(net, obs[idx], mu_n[idx], sigma_raw_n[idx])[0]
        metrics[f"n_{name}"] = int(len(idx))
        metrics[f"{name}_trajectories"] = int(len(np.unique(group_ids[idx.numpy()])))
        if name == "test":
            for z in range(n_skills):
                metrics[f"test_nmse_skill{z}"] = float(nmse[z].mean())
    return net, log, metrics


def save_skill_net(path, net: SkillNet, body: str = DEFAULT_BODY):
    """Save ``{"config", "state_dict"}`` of a :class:`SkillNet` atomically (see :func:`load_skill_net`), and
    ``body`` where it is not the cheetah."""
    from ist.io import save_torch

    state = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    return save_torch(path, {"config": dict(net.config), "state_dict": state, **body_record(body)})


def load_skill_net(path, device: str | torch.device = "cpu", body: str | None = None) -> SkillNet:
    """Rebuild a :class:`SkillNet` saved by :func:`save_skill_net` (``SkillNet(**config)``), in eval mode;
    ``body`` refuses another body's skills."""
    from ist.io import load_torch

    ckpt = load_torch(path, map_location="cpu")
    if body is not None:
        check_body(recorded_body(ckpt), body, str(path))
    net = SkillNet(**ckpt["config"])
    net.load_state_dict(ckpt["state_dict"])
    return net.to(device).eval()
