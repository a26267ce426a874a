"""Soft Actor-Critic: the one SAC that DIAYN, the transfer methods and the SAC baseline share.

The algorithm is the SAC of Haarnoja et al. (2018) with automatic temperature tuning, as in
CleanRL's ``sac_continuous_action.py`` (the anchor in REFERENCE.md), written for speed on a
small CPU:

* the twin Q networks are one stacked network (weights of shape ``(2, in, out)``, evaluated
  with ``torch.baddbmm``), so both critics cost one batched product per layer and one
  optimizer;
* the whole gradient step (target, critic loss, backward, Adam step, actor loss, backward,
  Adam step, temperature step, Polyak target update) is one function, :meth:`SAC._update_step`,
  compiled by ``torch.compile`` when ``SACConfig.compile`` is true (eager otherwise, same
  numerics up to float rounding);
* gradients come from ``torch.autograd.grad`` and feed :class:`Adam`, a foreach Adam that
  ``torch.compile`` traces into the same graph; the target update is one ``torch._foreach_lerp_``;
* random numbers (batch indices and the two reparameterisation noises) are drawn outside the
  compiled function from the agent's own ``torch.Generator``, so compiled and eager updates
  consume identical random streams;
* nothing inside the update calls ``.item()``: losses come back as tensors.

Choices, where implementations differ:

* log-std is squashed smoothly into ``[LOG_STD_MIN, LOG_STD_MAX] = [-5, 2]`` with a tanh
  (CleanRL), so its gradient never dies at a clamp;
* the tanh correction ``log(1 - tanh(u)^2)`` is computed in the exact, stable form
  ``2 (log 2 - u - softplus(-2u))`` instead of adding an epsilon;
* the temperature loss is ``-(log_alpha * (log_pi + target_entropy)).mean()`` (SB3's form,
  whose gradient does not scale with alpha);
* the actor loss differentiates through the *online* twin Q (min of the two) with the Q
  weights detached, so the actor step never writes gradients into the critic;
* terminations mask the bootstrap term; time-limit truncations bootstrap (``train`` stores
  ``terminated``, never ``truncated``).

Speed (benchmarks/README.md, 2-core CPU, obs 17 / act 6 / 2x256 / batch 256): the compiled
update runs about 2x a CleanRL-style eager update, ``compile=False`` about 1.3x. The first
compile of a given set of shapes takes about 35 s on 2 cores; torch's on-disk inductor cache
brings later compiles of the same shapes down to about 5 s. Threads: this module never calls
``torch.set_num_threads``; on a CPU shared with other busy processes use 1 thread (2 threads
then stall on each other, 10-50x slower); on an idle machine use all cores.

``python -m ist.sac ENV_ID --steps N --seed S --json`` trains on any Gymnasium env id with a
continuous (Box) action space and prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, NamedTuple, Sequence

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from ist.io import load_torch, save_torch

LOG_STD_MIN = -5.0
LOG_STD_MAX = 2.0


# ----------------------------------------------------------------------------- configuration


@dataclass
class SACConfig:
    """Hyperparameters of :class:`SAC` (defaults: CleanRL's SAC for MuJoCo)."""

    hidden_sizes: tuple[int, ...] = (256, 256)  # hidden layer widths of actor and both critics
    policy_lr: float = 3e-4  # Adam learning rate of the actor
    q_lr: float = 1e-3  # Adam learning rate of the twin critics
    gamma: float = 0.99  # discount
    tau: float = 0.005  # Polyak step of the target critics (target += tau * (online - target))
    batch_size: int = 256  # transitions per gradient step
    buffer_size: int = 100_000  # replay capacity (transitions)
    learning_starts: int = 5_000  # uniform-random actions before this many env steps, no updates
    updates_per_step: int = 1  # gradient steps per env step once learning has started
    alpha: float | str = "auto"  # a fixed temperature (e.g. 0.1) or "auto" (tuned to target_entropy)
    alpha_lr: float = 3e-4  # Adam learning rate of log(alpha) when alpha == "auto"
    init_alpha: float = 1.0  # starting temperature when alpha == "auto"
    target_entropy: float | None = None  # None = -act_dim
    compile: bool = True  # torch.compile the whole update; False = eager, same numerics
    device: str = "auto"  # auto | cpu | cuda (auto = cuda when available)

    def __post_init__(self) -> None:
        self.hidden_sizes = tuple(int(h) for h in self.hidden_sizes)
        if len(self.hidden_sizes) == 0 or any(h <= 0 for h in self.hidden_sizes):
            raise ValueError(f"hidden_sizes must be a non-empty tuple of positive ints, got {self.hidden_sizes!r}")
        for name in ("policy_lr", "q_lr", "alpha_lr", "init_alpha"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0 and math.isfinite(v)):
                raise ValueError(f"{name} must be a positive finite float, got {v!r}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {self.gamma!r}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau!r}")
        for name in ("batch_size", "buffer_size", "updates_per_step"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"{name} must be an int >= 1, got {v!r}")
        if not (isinstance(self.learning_starts, int) and self.learning_starts >= 0):
            raise ValueError(f"learning_starts must be an int >= 0, got {self.learning_starts!r}")
        if isinstance(self.alpha, str):
            if self.alpha != "auto":
                raise ValueError(f"alpha must be 'auto' or a float >= 0, got {self.alpha!r}")
        elif not (isinstance(self.alpha, (int, float)) and self.alpha >= 0):
            raise ValueError(f"alpha must be 'auto' or a float >= 0, got {self.alpha!r}")
        if self.target_entropy is not None and not isinstance(self.target_entropy, (int, float)):
            raise ValueError(f"target_entropy must be a float or None (= -act_dim), got {self.target_entropy!r}")
        if self.device not in ("auto", "cpu", "cuda") and not str(self.device).startswith("cuda:"):
            raise ValueError(f"device must be one of auto | cpu | cuda, got {self.device!r}")
        if not isinstance(self.compile, bool):
            raise ValueError(f"compile must be True or False, got {self.compile!r}")


def resolve_device(device: str) -> torch.device:
    """``auto`` -> CUDA when available, else CPU; ``cuda`` without a GPU is an error."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if str(device).startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"device={device!r} but CUDA is not available; use device='cpu' or 'auto'")
    return torch.device(device)


# ----------------------------------------------------------------------------- replay buffer


class Batch(NamedTuple):
    """A batch of transitions; ``rew`` and ``terminated`` have shape ``(B,)``."""

    obs: torch.Tensor
    act: torch.Tensor
    rew: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor


class ReplayBuffer:
    """A ring buffer of preallocated float32 tensors (no Python lists of transitions)."""

    def __init__(self, obs_dim: int, act_dim: int, capacity: int, device: str | torch.device = "cpu") -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity!r}")
        self.obs_dim, self.act_dim, self.capacity = int(obs_dim), int(act_dim), int(capacity)
        self.device = torch.device(device)
        kw = dict(dtype=torch.float32, device=self.device)
        self.obs = torch.zeros(capacity, obs_dim, **kw)
        self.act = torch.zeros(capacity, act_dim, **kw)
        self.rew = torch.zeros(capacity, **kw)
        self.next_obs = torch.zeros(capacity, obs_dim, **kw)
        self.terminated = torch.zeros(capacity, **kw)
        self.ptr = 0  # next slot to write
        self.size = 0  # filled slots

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, act: np.ndarray, rew: float, next_obs: np.ndarray, terminated: bool | float) -> None:
        """Store one transition, overwriting the oldest once full."""
        i = self.ptr
        self.obs[i] = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        self.act[i] = torch.as_tensor(np.asarray(act, dtype=np.float32))
        self.rew[i] = float(rew)
        self.next_obs[i] = torch.as_tensor(np.asarray(next_obs, dtype=np.float32))
        self.terminated[i] = float(terminated)
        self.ptr = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, generator: torch.Generator) -> Batch:
        """``batch_size`` transitions drawn uniformly (with replacement) from the filled slots."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty ReplayBuffer")
        idx = torch.randint(0, self.size, (batch_size,), generator=generator, device=generator.device)
        idx = idx.to(self.device)
        return Batch(self.obs[idx], self.act[idx], self.rew[idx], self.next_obs[idx], self.terminated[idx])

    def state_dict(self) -> dict[str, Any]:
        n = self.size
        return {
            "obs": self.obs[:n].clone(), "act": self.act[:n].clone(), "rew": self.rew[:n].clone(),
            "next_obs": self.next_obs[:n].clone(), "terminated": self.terminated[:n].clone(),
            "ptr": self.ptr, "size": self.size, "capacity": self.capacity,
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        if int(d["capacity"]) != self.capacity:
            raise ValueError(f"buffer capacity mismatch: checkpoint {d['capacity']}, buffer {self.capacity}")
        n = int(d["size"])
        for k in ("obs", "act", "rew", "next_obs", "terminated"):
            getattr(self, k)[:n] = d[k].to(self.device)
        self.ptr, self.size = int(d["ptr"]), n


# ----------------------------------------------------------------------------- networks


def mlp(sizes: Sequence[int]) -> nn.Sequential:
    """Linear layers of the given widths with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Tanh-squashed diagonal Gaussian policy; ``forward`` gives the pre-squash mean and log-std."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int]) -> None:
        super().__init__()
        self.trunk = nn.Sequential(mlp([obs_dim, *hidden_sizes]), nn.ReLU())
        self.mean = nn.Linear(hidden_sizes[-1], act_dim)
        self.log_std = nn.Linear(hidden_sizes[-1], act_dim)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.trunk(obs)
        log_std = torch.tanh(self.log_std(h))
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1)  # smooth clamp to [-5, 2]
        return self.mean(h), log_std

    def sample(self, obs: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised action ``tanh(mean + std * noise)`` and its log-probability, shape (B,)."""
        mean, log_std = self(obs)
        u = mean + log_std.exp() * noise
        return torch.tanh(u), tanh_gaussian_log_prob(u, mean, log_std)


class TwinQ(nn.Module):
    """Two Q networks stacked into one: layer weights of shape ``(2, in, out)``, applied with baddbmm.

    ``forward(obs, act)`` returns both critics' values, shape ``(2, B)``. Each member is
    initialised like ``nn.Linear`` (uniform in +-1/sqrt(fan_in)), independently.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int], members: int = 2) -> None:
        super().__init__()
        sizes = [obs_dim + act_dim, *hidden_sizes, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(fan_in)
            self.weights.append(nn.Parameter(torch.empty(members, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(members, 1, fan_out).uniform_(-bound, bound)))

    def forward(self, obs: torch.Tensor, act: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        x = torch.cat([obs, act], dim=-1)
        x = x.unsqueeze(0).expand(self.weights[0].shape[0], *x.shape)  # (2, B, in)
        n = len(self.weights)
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if detach_params:
                w, b = w.detach(), b.detach()
            x = torch.baddbmm(b, x, w)
            if i < n - 1:
                x = F.relu(x)
        return x.squeeze(-1)


# ----------------------------------------------------------------------------- loss pieces (pure)


def tanh_gaussian_log_prob(u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log pi(tanh(u)) for u ~ N(mean, exp(log_std)^2), summed over the last (action) dimension.

    Normal log-density of u minus sum log(1 - tanh(u)^2), the latter in the stable form
    ``2 (log 2 - u - softplus(-2 u))``.
    """
    normal = -0.5 * ((u - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    log_det = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    return (normal - log_det).sum(-1)


def q_target(rew: torch.Tensor, terminated: torch.Tensor, next_q: torch.Tensor, next_log_prob: torch.Tensor,
             alpha: torch.Tensor | float, gamma: float) -> torch.Tensor:
    """Soft Bellman target r + gamma (1 - terminated) (min_i Q'_i(s', a') - alpha log pi(a'|s')).

    ``next_q`` has shape (2, B) (both target critics) or (B,) (already the minimum).
    """
    if next_q.dim() == 2:
        next_q = next_q.min(0).values
    return rew + gamma * (1.0 - terminated) * (next_q - alpha * next_log_prob)


def critic_loss(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Sum over the critics of the mean squared TD error; ``q`` is (2, B), ``target`` (B,)."""
    return ((q - target.unsqueeze(0)) ** 2).mean(-1).sum()


def actor_loss(q: torch.Tensor, log_prob: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """E[alpha log pi(a|s) - min_i Q_i(s, a)], ``q`` of shape (2, B) or (B,)."""
    if q.dim() == 2:
        q = q.min(0).values
    return (alpha * log_prob - q).mean()


def temperature_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """-E[log_alpha (log pi + target_entropy)]: raises alpha while the entropy is below target."""
    return -(log_alpha * (log_prob.detach() + target_entropy)).mean()


# ----------------------------------------------------------------------------- optimizer


class Adam:
    """Adam (Kingma & Ba, 2015; PyTorch's defaults, no weight decay) over a list of tensors.

    Written with ``torch._foreach_*`` ops and a tensor step count so that ``torch.compile``
    traces it into the update's graph (``torch.optim.Adam``'s fused kernel and ``zero_grad``
    break graphs). ``step(grads)`` takes the gradients explicitly (``torch.autograd.grad``), so
    no ``.grad`` fields are kept or zeroed. Matches ``torch.optim.Adam`` up to float rounding.
    """

    def __init__(self, params, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        self.params = list(params)
        self.lr, self.betas, self.eps = float(lr), betas, float(eps)
        self.exp_avg = [torch.zeros_like(p, requires_grad=False) for p in self.params]
        self.exp_avg_sq = [torch.zeros_like(p, requires_grad=False) for p in self.params]
        self.steps = torch.zeros((), dtype=torch.float32, device=self.params[0].device)

    @torch.no_grad()
    def step(self, grads: Sequence[torch.Tensor]) -> None:
        beta1, beta2 = self.betas
        grads = list(grads)
        self.steps.add_(1)
        torch._foreach_lerp_(self.exp_avg, grads, 1 - beta1)  # m <- beta1 m + (1 - beta1) g
        torch._foreach_mul_(self.exp_avg_sq, beta2)  # v <- beta2 v + (1 - beta2) g^2
        torch._foreach_addcmul_(self.exp_avg_sq, grads, grads, 1 - beta2)
        step_size = self.lr / (1 - beta1**self.steps)
        bias_correction2_sqrt = (1 - beta2**self.steps).sqrt()
        denom = torch._foreach_sqrt(self.exp_avg_sq)
        torch._foreach_div_(denom, bias_correction2_sqrt)
        torch._foreach_add_(denom, self.eps)
        update = torch._foreach_div(self.exp_avg, denom)
        torch._foreach_mul_(update, step_size)
        torch._foreach_sub_(self.params, update)  # p <- p - lr m_hat / (sqrt(v_hat) + eps)

    def state_dict(self) -> dict[str, Any]:
        return {"exp_avg": [t.clone() for t in self.exp_avg], "exp_avg_sq": [t.clone() for t in self.exp_avg_sq],
                "steps": self.steps.clone(), "lr": self.lr, "betas": list(self.betas), "eps": self.eps}

    def load_state_dict(self, d: dict[str, Any]) -> None:
        with torch.no_grad():
            for dst, src in zip(self.exp_avg + self.exp_avg_sq, list(d["exp_avg"]) + list(d["exp_avg_sq"])):
                dst.copy_(src)
            self.steps.copy_(d["steps"])
        self.lr, self.betas, self.eps = float(d["lr"]), tuple(d["betas"]), float(d["eps"])


# ----------------------------------------------------------------------------- the agent


class SAC:
    """Soft Actor-Critic with stacked twin critics and a (optionally compiled) one-function update."""

    def __init__(self, obs_dim: int, act_dim: int, config: SACConfig | None = None, seed: int = 0) -> None:
        config = SACConfig() if config is None else config
        self.config, self.obs_dim, self.act_dim, self.seed = config, int(obs_dim), int(act_dim), int(seed)
        self.device = resolve_device(config.device)
        with torch.random.fork_rng(devices=[]):  # seeded initialisation, global RNG left untouched
            torch.manual_seed(seed)
            self.actor = Actor(obs_dim, act_dim, config.hidden_sizes).to(self.device)
            self.qf = TwinQ(obs_dim, act_dim, config.hidden_sizes).to(self.device)
            self.qf_target = TwinQ(obs_dim, act_dim, config.hidden_sizes).to(self.device)
        self.qf_target.load_state_dict(self.qf.state_dict())
        self.qf_target.requires_grad_(False)

        self.actor_opt = Adam(self.actor.parameters(), lr=config.policy_lr)
        self.q_opt = Adam(self.qf.parameters(), lr=config.q_lr)
        self.autotune = config.alpha == "auto"
        init = config.init_alpha if self.autotune else max(float(config.alpha), 1e-30)
        self.log_alpha = torch.tensor(math.log(init), device=self.device, requires_grad=self.autotune)
        self.fixed_alpha = None if self.autotune else float(config.alpha)
        self.alpha_opt = Adam([self.log_alpha], lr=config.alpha_lr) if self.autotune else None
        self.target_entropy = float(-act_dim if config.target_entropy is None else config.target_entropy)

        self.buffer = ReplayBuffer(obs_dim, act_dim, config.buffer_size, self.device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)  # batch indices, policy noise
        self.np_rng = np.random.default_rng(seed)  # uniform warm-up actions
        self.num_updates = 0

        self._online_params = list(self.qf.parameters())
        self._target_params = list(self.qf_target.parameters())
        self._update_fn = torch.compile(self._update_step) if config.compile else self._update_step

    # -- acting

    @property
    def alpha(self) -> float:
        return self.fixed_alpha if self.fixed_alpha is not None else float(self.log_alpha.detach().exp())

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Policy action(s) in [-1, 1]^act_dim for obs of shape (obs_dim,) or (B, obs_dim)."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        single = o.dim() == 1
        o = o.unsqueeze(0) if single else o
        mean, log_std = self.actor(o)
        if deterministic:
            a = torch.tanh(mean)
        else:
            noise = torch.randn(mean.shape, generator=self.generator, device=self.device)
            a = torch.tanh(mean + log_std.exp() * noise)
        a = a.cpu().numpy()
        return a[0] if single else a

    def random_action(self) -> np.ndarray:
        """A uniform action in [-1, 1]^act_dim from the agent's numpy generator (warm-up)."""
        return self.np_rng.uniform(-1.0, 1.0, self.act_dim).astype(np.float32)

    # -- learning

    def sample_batch(self) -> Batch:
        """``config.batch_size`` transitions from the replay buffer (agent's generator)."""
        return self.buffer.sample(self.config.batch_size, self.generator)

    def update(self, batch: Batch | None = None) -> dict[str, torch.Tensor]:
        """One gradient step of critics, actor, temperature and targets; returns detached tensors."""
        batch = self.sample_batch() if batch is None else Batch(*(t.detach() for t in batch))  # relabels carry no graph
        shape = (batch.obs.shape[0], self.act_dim)
        noise_next = torch.randn(shape, generator=self.generator, device=self.device)
        noise_pi = torch.randn(shape, generator=self.generator, device=self.device)
        if self.config.compile:
            with torch._dynamo.config.patch(trace_autograd_ops=True):  # trace torch.autograd.grad into the graph
                out = self._update_fn(*batch, noise_next, noise_pi)
        else:
            out = self._update_step(*batch, noise_next, noise_pi)
        self.num_updates += 1
        return out

    def _update_step(self, obs, act, rew, next_obs, terminated, noise_next, noise_pi) -> dict[str, torch.Tensor]:
        """The whole SAC gradient step, top to bottom (compiled as one function when configured)."""
        cfg = self.config
        alpha = self.log_alpha.detach().exp() if self.autotune else self.fixed_alpha

        # 1. soft Bellman target from the target critics; terminations mask the bootstrap
        with torch.no_grad():
            next_act, next_log_prob = self.actor.sample(next_obs, noise_next)
            next_q = self.qf_target(next_obs, next_act)
            target = q_target(rew, terminated, next_q, next_log_prob, alpha, cfg.gamma)

        # 2. critic step (both critics at once)
        q = self.qf(obs, act)
        q_loss = critic_loss(q, target)
        self.q_opt.step(torch.autograd.grad(q_loss, self.q_opt.params))

        # 3. actor step through the online critics (weights detached: no critic gradients)
        pi_act, log_prob = self.actor.sample(obs, noise_pi)
        pi_loss = actor_loss(self.qf(obs, pi_act, detach_params=True), log_prob, alpha)
        self.actor_opt.step(torch.autograd.grad(pi_loss, self.actor_opt.params))

        # 4. temperature step towards the target entropy
        if self.autotune:
            a_loss = temperature_loss(self.log_alpha, log_prob, self.target_entropy)
            self.alpha_opt.step(torch.autograd.grad(a_loss, self.alpha_opt.params))
        else:
            a_loss = torch.zeros((), device=obs.device)

        # 5. Polyak update of the target critics, one fused op
        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._online_params, cfg.tau)

        return {
            "q_loss": q_loss.detach(),
            "actor_loss": pi_loss.detach(),
            "alpha_loss": a_loss.detach(),
            "alpha": self.log_alpha.detach().exp() if self.autotune else torch.full((), alpha, device=obs.device),
            "entropy": -log_prob.detach().mean(),
            "q_mean": q.detach().mean(),
        }

    # -- checkpoints

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-identically: nets, targets, optimizers, alpha, buffer, RNGs."""
        return {
            "actor": self.actor.state_dict(),
            "qf": self.qf.state_dict(),
            "qf_target": self.qf_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "q_opt": self.q_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict() if self.alpha_opt is not None else {},
            "log_alpha": self.log_alpha.detach().clone(),
            "buffer": self.buffer.state_dict(),
            "generator": self.generator.get_state(),
            "np_rng": _np_rng_state(self.np_rng),
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        self.actor.load_state_dict(d["actor"])
        self.qf.load_state_dict(d["qf"])
        self.qf_target.load_state_dict(d["qf_target"])
        self.actor_opt.load_state_dict(d["actor_opt"])
        self.q_opt.load_state_dict(d["q_opt"])
        if self.alpha_opt is not None:
            self.alpha_opt.load_state_dict(d["alpha_opt"])
        with torch.no_grad():
            self.log_alpha.copy_(d["log_alpha"])
        self.buffer.load_state_dict(d["buffer"])
        self.generator.set_state(d["generator"].cpu())  # generator states are CPU byte tensors
        _np_rng_load(self.np_rng, d["np_rng"])
        self.num_updates = int(d["num_updates"])


def _np_rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """A numpy Generator's state as plain ints/strings (loadable with weights_only=True)."""
    s = rng.bit_generator.state
    return {"bit_generator": s["bit_generator"], "state": str(s["state"]["state"]), "inc": str(s["state"]["inc"]),
            "has_uint32": int(s["has_uint32"]), "uinteger": int(s["uinteger"])}


def _np_rng_load(rng: np.random.Generator, d: dict[str, Any]) -> None:
    rng.bit_generator.state = {"bit_generator": d["bit_generator"],
                               "state": {"state": int(d["state"]), "inc": int(d["inc"])},
                               "has_uint32": int(d["has_uint32"]), "uinteger": int(d["uinteger"])}


# ----------------------------------------------------------------------------- training loop


@dataclass
class TrainResult:
    """What :func:`train` reports; ``episodes`` has one dict per finished episode."""

    episodes: list[dict] = field(default_factory=list)
    steps: int = 0
    updates: int = 0
    updates_per_s: float = 0.0  # gradient steps per second of wall time since the first update (this call)
    steps_per_s: float = 0.0  # env steps per second of this call
    seconds: float = 0.0  # wall time of this call
    final_return: float = float("nan")  # mean return of the last 10 finished episodes
    compile_seconds: float = 0.0  # wall time of the first update of this call (compilation when compile=True)


def episode_seed(seed: int, episode: int) -> int:
    """The ``env.reset`` seed of an episode, a deterministic function of (run seed, episode index)."""
    return int(np.random.SeedSequence([int(seed), int(episode)]).generate_state(1)[0])


def _to_env_action(a: np.ndarray, space: gym.spaces.Box) -> np.ndarray:
    """Rescale a policy action in [-1, 1] to the env's Box bounds."""
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    return (low + (a.astype(np.float64) + 1.0) * 0.5 * (high - low)).astype(space.dtype)


def check_box_action_space(env: gym.Env) -> gym.spaces.Box:
    """The env's action space, which must be a bounded ``gymnasium.spaces.Box``."""
    space = env.action_space
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(f"SAC needs a continuous action space (gymnasium.spaces.Box), got {space!r}")
    if not (np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))):
        raise ValueError(f"SAC needs a bounded Box action space (finite low/high), got {space!r}")
    return space


def _final_return(episodes: list[dict]) -> float:
    last = episodes[-10:]
    return float(np.mean([e["return"] for e in last])) if last else float("nan")


def train(env: gym.Env, agent: SAC, total_steps: int, *, seed: int = 0,
          relabel: Callable[[Batch], Batch] | None = None,
          extra_state: dict[str, Any] | None = None,
          checkpoint_path: str | Path | None = None, checkpoint_every: int = 10_000,
          episode_info_keys: Sequence[str] = ("success",),
          progress: str | None = None,
          postfix: Callable[[], dict] | None = None,
          stop: Callable[[list[dict]], bool] | None = None) -> TrainResult:
    """Run SAC on ``env`` for ``total_steps`` env steps (resuming from ``checkpoint_path`` if it exists).

    Before ``agent.config.learning_starts`` steps actions are uniform in [-1, 1]; afterwards the
    stochastic policy acts and ``updates_per_step`` gradient steps follow each env step, each on a
    sampled batch passed through ``relabel`` first (if given). Policy actions are rescaled to the
    env's Box bounds; the buffer stores the policy-space action. Episode ``i`` starts with
    ``env.reset(seed=episode_seed(seed, i))``, so a resumed run needs no env state.

    Checkpoints (atomic, ``ist.io.save_torch``) are written at the first episode end after every
    ``checkpoint_every`` steps and at the end of the call; they hold the agent's state, each
    ``extra_state`` object's ``state_dict()``, the episode list and the counters. A run killed and
    restarted with the same arguments ends with the same weights as an unbroken one (on CPU).
    Asking a finished checkpoint for more steps continues from a fresh episode.
    ``stop(episodes)`` is called at every episode end; a true result ends training.
    """
    space = check_box_action_space(env)
    if space.shape != (agent.act_dim,):
        raise ValueError(f"env action shape {space.shape} does not match agent act_dim={agent.act_dim}")
    if total_steps < 0:
        raise ValueError(f"total_steps must be >= 0, got {total_steps!r}")
    if checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be >= 1, got {checkpoint_every!r}")
    cfg = agent.config
    extra_state = extra_state or {}
    episodes: list[dict] = []
    step, episode = 0, 0
    checkpoint_path = Path(checkpoint_path) if checkpoint_path is not None else None

    if checkpoint_path is not None and checkpoint_path.exists():
        ck = load_torch(checkpoint_path, map_location=agent.device)
        agent.load_state_dict(ck["agent"])
        for name, obj in extra_state.items():
            obj.load_state_dict(ck["extra"][name])
        episodes, step, episode = list(ck["episodes"]), int(ck["step"]), int(ck["episode"])

    def save() -> None:
        if checkpoint_path is None:
            return
        save_torch(checkpoint_path, {
            "agent": agent.state_dict(),
            "extra": {name: obj.state_dict() for name, obj in extra_state.items()},
            "episodes": episodes, "step": step, "episode": episode,
        })

    result = TrainResult(episodes=episodes, steps=step, updates=agent.num_updates)
    if step >= total_steps or (stop is not None and episodes and stop(episodes)):
        result.final_return = _final_return(episodes)
        return result

    bar = None
    if progress is not None:
        from tqdm.auto import tqdm

        bar = tqdm(total=total_steps, initial=step, desc=progress, unit="step", dynamic_ncols=True)

    t_start = time.perf_counter()
    t_first_update = None
    updates_this_call = 0
    step_at_start = step
    next_checkpoint = (step // checkpoint_every + 1) * checkpoint_every
    obs, _ = env.reset(seed=episode_seed(seed, episode))
    ep_return, ep_length = 0.0, 0
    try:
        while step < total_steps:
            a = agent.random_action() if step < cfg.learning_starts else agent.act(obs)
            next_obs, reward, terminated, truncated, info = env.step(_to_env_action(a, space))
            agent.buffer.add(obs, a, float(reward), next_obs, bool(terminated))
            obs = next_obs
            step += 1
            ep_return += float(reward)
            ep_length += 1

            if step > cfg.learning_starts:
                for _ in range(cfg.updates_per_step):
                    batch = agent.sample_batch()
                    if relabel is not None:
                        batch = relabel(batch)
                    if t_first_update is None:
                        t_first_update = time.perf_counter()
                        agent.update(batch)
                        result.compile_seconds = time.perf_counter() - t_first_update
                    else:
                        agent.update(batch)
                    updates_this_call += 1

            if terminated or truncated:
                ep = {"episode": episode, "step": step, "return": ep_return, "length": ep_length}
                for k in episode_info_keys:
                    v = info.get(k, 0)
                    if isinstance(v, (bool, np.bool_)):
                        ep[k] = int(v)
                    elif isinstance(v, (int, float, np.number)):
                        ep[k] = float(v)
                    else:  # plain containers only, so the checkpoint loads with weights_only=True
                        ep[k] = np.asarray(v).tolist()
                episodes.append(ep)
                episode += 1
                if step >= next_checkpoint:
                    save()
                    next_checkpoint = (step // checkpoint_every + 1) * checkpoint_every
                if stop is not None and stop(episodes):
                    break
                obs, _ = env.reset(seed=episode_seed(seed, episode))
                ep_return, ep_length = 0.0, 0

            if bar is not None and (step % 1000 == 0 or step == total_steps):
                bar.update(step - bar.n)
                shown = {"ret10": f"{_final_return(episodes):.1f}", "alpha": f"{agent.alpha:.3g}"}
                if postfix is not None:
                    shown.update(postfix())
                bar.set_postfix(shown, refresh=False)
        save()
    finally:
        if bar is not None:
            bar.close()

    t_end = time.perf_counter()
    result.steps, result.updates = step, agent.num_updates
    result.seconds = t_end - t_start
    result.steps_per_s = (step - step_at_start) / max(result.seconds, 1e-9)
    if t_first_update is not None and updates_this_call > 1:
        # exclude the first (compiling) update from the rate
        result.updates_per_s = (updates_this_call - 1) / max(t_end - t_first_update - result.compile_seconds, 1e-9)
    result.final_return = _final_return(episodes)
    return result


# ----------------------------------------------------------------------------- command line


def _alpha_arg(text: str) -> float | str:
    if text == "auto":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--alpha must be 'auto' or a float >= 0, got {text!r}") from None


def main(argv: Sequence[str] | None = None) -> dict:
    """``python -m ist.sac ENV_ID --steps N --seed S --json``: train and report."""
    d = SACConfig()
    p = argparse.ArgumentParser(prog="python -m ist.sac", description="Train the project's SAC on a Gymnasium env.")
    p.add_argument("env_id", help="a Gymnasium env id with a continuous (Box) action space, e.g. Pendulum-v1")
    p.add_argument("--steps", type=int, default=20_000, help="env steps (default 20000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object (else a short text summary)")
    p.add_argument("--hidden", type=int, nargs="+", default=list(d.hidden_sizes), help="hidden sizes, e.g. 256 256")
    p.add_argument("--policy-lr", type=float, default=d.policy_lr)
    p.add_argument("--q-lr", type=float, default=d.q_lr)
    p.add_argument("--gamma", type=float, default=d.gamma)
    p.add_argument("--tau", type=float, default=d.tau)
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--buffer-size", type=int, default=d.buffer_size)
    p.add_argument("--learning-starts", type=int, default=d.learning_starts)
    p.add_argument("--updates-per-step", type=int, default=d.updates_per_step)
    p.add_argument("--alpha", default="auto", type=_alpha_arg, help="'auto' or a fixed temperature, e.g. 0.1")
    p.add_argument("--target-entropy", type=float, default=None)
    p.add_argument("--no-compile", action="store_true", help="eager update (same numerics)")
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    p.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's choice)")
    p.add_argument("--checkpoint", default=None, help="checkpoint file (resumed from if it exists)")
    p.add_argument("--progress", action="store_true", help="show a progress bar on stderr")
    args = p.parse_args(argv)

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    cfg = SACConfig(hidden_sizes=tuple(args.hidden), policy_lr=args.policy_lr, q_lr=args.q_lr, gamma=args.gamma,
                    tau=args.tau, batch_size=args.batch_size, buffer_size=args.buffer_size,
                    learning_starts=args.learning_starts, updates_per_step=args.updates_per_step, alpha=args.alpha,
                    target_entropy=args.target_entropy, compile=not args.no_compile, device=args.device)
    env = gym.make(args.env_id)
    try:
        check_box_action_space(env)
        obs_shape = env.observation_space.shape
        if obs_shape is None or len(obs_shape) != 1:
            raise ValueError(f"SAC needs a flat Box observation space, got {env.observation_space!r}")
        agent = SAC(obs_shape[0], env.action_space.shape[0], cfg, seed=args.seed)
        res = train(env, agent, args.steps, seed=args.seed, checkpoint_path=args.checkpoint,
                    progress=args.env_id if args.progress else None)
    finally:
        env.close()
    out = {"env_id": args.env_id, "seed": args.seed, "steps": res.steps, "episodes": len(res.episodes),
           "final_return": res.final_return, "updates": res.updates, "updates_per_s": res.updates_per_s,
           "steps_per_s": res.steps_per_s, "seconds": res.seconds, "compile_seconds": res.compile_seconds,
           "compile": cfg.compile, "device": str(agent.device), "threads": torch.get_num_threads()}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{args.env_id}: final_return {res.final_return:.1f} over {len(res.episodes)} episodes, "
              f"{res.steps} steps, {res.updates_per_s:.0f} updates/s")
    return out


if __name__ == "__main__":
    try:
        main()
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
