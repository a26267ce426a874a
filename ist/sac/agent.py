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

Populations: :class:`PopulationSAC` holds M independent learners (own weights, Adam state,
temperature, buffer, generators and env) as stacked parameters, so one compiled update advances
all M with batched products; member i follows ``SAC(seed=seeds[i])`` up to float rounding.
:func:`train` (one learner) and :func:`train_population` (M) share one loop.
``SACConfig.dtype = "bfloat16"`` runs the update's matrix products under bf16 autocast (AMX on
this CPU); weights, optimizer state and losses stay fp32.

Speed (benchmarks/README.md, 2-core CPU, obs 17 / act 6 / 2x256 / batch 256): the compiled
update runs about 2.2x a CleanRL-style eager update, ``compile=False`` about 1.3x; a population
of 8 about 2.4x in member-updates per second (fp32) and 5.3x (bf16). The update is bound by
its products and by memory traffic (Adam reads and writes 16 bytes a parameter a step), not by
dispatch, so stacking learners gains little in fp32 and most through bf16 products. The first
compile of a given set of shapes takes about 35 s on 2 cores; torch's on-disk inductor cache
brings later compiles of the same shapes down to about 5 s. Threads: this module never calls
``torch.set_num_threads``; on a CPU shared with other busy processes use 1 thread (2 threads
then stall on each other, 10-50x slower); on an idle machine use all cores.

``python -m ist.sac ENV_ID --steps N --seed S --json`` trains on any Gymnasium env id with a
continuous (Box) action space and prints one JSON object.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import sys
import time
from dataclasses import dataclass, field, replace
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
    dtype: str = "float32"  # float32 | bfloat16 (autocast of the networks' products in the update; weights stay fp32)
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
        if self.dtype not in ("float32", "bfloat16"):
            raise ValueError(f"dtype must be one of float32 | bfloat16, got {self.dtype!r}")
        if not isinstance(self.compile, bool):
            raise ValueError(f"compile must be True or False, got {self.compile!r}")


def keep_freed_memory() -> bool:
    """Ask glibc to keep freed large blocks in the heap instead of unmapping them (Linux only).

    A compiled update allocates its multi-MB intermediates afresh every call; by default glibc
    returns such blocks to the OS on free, so every call page-faults them in again (measured on
    this project's CPU: 2,500 page faults and 4.5 ms of system time per M = 3 population update,
    about 13 % of its wall time). Process-wide and harmless for a training process; called by
    the first agent created. Returns whether the settings took effect.
    """
    global _MALLOC_TUNED
    if _MALLOC_TUNED is None:
        _MALLOC_TUNED = False
        if sys.platform.startswith("linux"):
            try:
                libc = ctypes.CDLL("libc.so.6")
                m_trim_threshold, m_top_pad, m_mmap_threshold = -1, -2, -3  # <malloc.h>
                ok = libc.mallopt(m_mmap_threshold, 32 << 20)  # glibc's maximum on 64-bit
                ok &= libc.mallopt(m_trim_threshold, 1 << 30)
                ok &= libc.mallopt(m_top_pad, 64 << 20)
                _MALLOC_TUNED = bool(ok)
            except (OSError, AttributeError):  # not glibc
                pass
    return _MALLOC_TUNED


_MALLOC_TUNED: bool | None = None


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

    FIELDS = ("obs", "act", "rew", "next_obs", "terminated")

    def __init__(self, obs_dim: int, act_dim: int, capacity: int, device: str | torch.device = "cpu",
                 storage: dict[str, torch.Tensor] | None = None) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity!r}")
        self.obs_dim, self.act_dim, self.capacity = int(obs_dim), int(act_dim), int(capacity)
        self.device = torch.device(device)
        if storage is None:
            storage = self.allocate((), obs_dim, act_dim, capacity, self.device)
        self.obs, self.act, self.rew, self.next_obs, self.terminated = (storage[k] for k in self.FIELDS)
        self.ptr = 0  # next slot to write
        self.size = 0  # filled slots

    @classmethod
    def allocate(cls, lead: tuple[int, ...], obs_dim: int, act_dim: int, capacity: int,
                 device: str | torch.device) -> dict[str, torch.Tensor]:
        """Zeroed float32 tensors for every field, each of shape ``(*lead, capacity, ·)``."""
        dims = {"obs": (obs_dim,), "act": (act_dim,), "rew": (), "next_obs": (obs_dim,), "terminated": ()}
        return {k: torch.zeros(*lead, capacity, *dims[k], dtype=torch.float32, device=torch.device(device))
                for k in cls.FIELDS}

    @classmethod
    def stacked(cls, members: int, obs_dim: int, act_dim: int, capacity: int,
                device: str | torch.device = "cpu") -> tuple[list["ReplayBuffer"], dict[str, torch.Tensor]]:
        """``members`` independent buffers whose tensors are rows of shared (members, capacity, ·) storage.

        Each buffer behaves as a ReplayBuffer of its own; the storage lets a population gather
        all its members' batches with one indexing op per field.
        """
        storage = cls.allocate((members,), obs_dim, act_dim, capacity, device)
        buffers = [cls(obs_dim, act_dim, capacity, device, storage={k: t[i] for k, t in storage.items()})
                   for i in range(members)]
        return buffers, storage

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
        for k in self.FIELDS:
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


def squash_log_std(raw: torch.Tensor) -> torch.Tensor:
    """Smooth clamp of a raw log-std into [LOG_STD_MIN, LOG_STD_MAX] (CleanRL's tanh form)."""
    return LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(raw) + 1)


def squashed_sample(mean: torch.Tensor, log_std: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Reparameterised action ``tanh(mean + std * noise)`` and its log-probability (summed over actions)."""
    u = mean + log_std.exp() * noise
    return torch.tanh(u), tanh_gaussian_log_prob(u, mean, log_std)


class Actor(nn.Module):
    """Tanh-squashed diagonal Gaussian policy; ``forward`` gives the pre-squash mean and log-std."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int]) -> None:
        super().__init__()
        self.trunk = nn.Sequential(mlp([obs_dim, *hidden_sizes]), nn.ReLU())
        self.mean = nn.Linear(hidden_sizes[-1], act_dim)
        self.log_std = nn.Linear(hidden_sizes[-1], act_dim)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.trunk(obs)
        return self.mean(h).float(), squash_log_std(self.log_std(h).float())  # fp32 out, also under autocast

    def sample(self, obs: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised action ``tanh(mean + std * noise)`` and its log-probability, shape (B,)."""
        return squashed_sample(*self(obs), noise)


class StackedActor(nn.Module):
    """M independent :class:`Actor` networks held as stacked weights, evaluated with batched products.

    Layer ``l`` has weights of shape ``(M, in, out)`` and biases ``(M, 1, out)``; the mean and
    log-std heads are one ``(M, hidden, 2 act_dim)`` layer. ``forward`` maps ``(M, B, obs_dim)`` to
    ``(M, B, act_dim)`` twice; member ``i`` computes what ``actors[i]`` computes, up to float rounding.
    """

    def __init__(self, actors: Sequence[Actor]) -> None:
        super().__init__()
        linears = [[m for m in a.trunk.modules() if isinstance(m, nn.Linear)] for a in actors]
        self.act_dim = actors[0].mean.out_features
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        with torch.no_grad():
            for layer in zip(*linears):
                self.weights.append(nn.Parameter(torch.stack([lin.weight.T for lin in layer]).contiguous()))
                self.biases.append(nn.Parameter(torch.stack([lin.bias[None] for lin in layer]).contiguous()))
            self.weights.append(nn.Parameter(torch.stack([torch.cat([a.mean.weight, a.log_std.weight]).T
                                                          for a in actors]).contiguous()))
            self.biases.append(nn.Parameter(torch.stack([torch.cat([a.mean.bias, a.log_std.bias])[None]
                                                         for a in actors]).contiguous()))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = obs
        n = len(self.weights)
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(b, x, w)
            if i < n - 1:
                x = F.relu(x)
        x = x.float()
        return x[..., : self.act_dim], squash_log_std(x[..., self.act_dim:])

    def sample(self, obs: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return squashed_sample(*self(obs), noise)

    def member_tensors(self, tensors: Sequence[torch.Tensor], i: int) -> list[torch.Tensor]:
        """Member ``i``'s slice of tensors laid out like ``self.parameters()``, in :class:`Actor`'s layout.

        Works for the parameters themselves and for anything parallel to them (Adam moments):
        ``tensors`` is all layer weights, then all biases; the result is Actor's parameter order.
        """
        a, n = self.act_dim, len(tensors) // 2
        ws, bs = tensors[:n], tensors[n:]
        out: list[torch.Tensor] = []
        for w, b in zip(ws[:-1], bs[:-1]):
            out += [w[i].T.clone(), b[i, 0].clone()]
        hw, hb = ws[-1][i], bs[-1][i, 0]
        return out + [hw[:, :a].T.clone(), hb[:a].clone(), hw[:, a:].T.clone(), hb[a:].clone()]

    @staticmethod
    def set_member_tensors(tensors: Sequence[torch.Tensor], i: int, solo: Sequence[torch.Tensor]) -> None:
        """Inverse of :meth:`member_tensors`: write an :class:`Actor`-order list into member ``i``'s slice."""
        n = len(tensors) // 2
        ws, bs = tensors[:n], tensors[n:]
        with torch.no_grad():
            for k in range(n - 1):
                ws[k][i].copy_(solo[2 * k].T)
                bs[k][i, 0].copy_(solo[2 * k + 1])
            t = 2 * (n - 1)
            ws[-1][i].copy_(torch.cat([solo[t], solo[t + 2]]).T)
            bs[-1][i, 0].copy_(torch.cat([solo[t + 1], solo[t + 3]]))


class TwinQ(nn.Module):
    """Two Q networks stacked into one: layer weights of shape ``(2, in, out)``, applied with baddbmm.

    ``forward(obs, act)`` returns both critics' values, shape ``(2, B)``. Each critic is
    initialised like ``nn.Linear`` (uniform in +-1/sqrt(fan_in)), independently.
    :meth:`stack` puts the twins of M learners into one module with weights ``(M, 2, in, out)``,
    which maps ``(M, B, ·)`` inputs to ``(M, 2, B)`` values with one batched product a layer.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int], critics: int = 2) -> None:
        super().__init__()
        sizes = [obs_dim + act_dim, *hidden_sizes, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(fan_in)
            self.weights.append(nn.Parameter(torch.empty(critics, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(critics, 1, fan_out).uniform_(-bound, bound)))

    @classmethod
    def stack(cls, twins: Sequence["TwinQ"]) -> "TwinQ":
        """The twins of several learners as one module (leading member axis on every parameter)."""
        out = cls.__new__(cls)
        nn.Module.__init__(out)
        with torch.no_grad():
            out.weights = nn.ParameterList([nn.Parameter(torch.stack(ws)) for ws in zip(*(t.weights for t in twins))])
            out.biases = nn.ParameterList([nn.Parameter(torch.stack(bs)) for bs in zip(*(t.biases for t in twins))])
        return out

    def forward(self, obs: torch.Tensor, act: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        lead = self.weights[0].shape[:-2]  # (2,) alone, (M, 2) for a population
        x = torch.cat([obs, act], dim=-1)  # (B, in) or (M, B, in)
        x = x.unsqueeze(-3).expand(*lead, *x.shape[-2:]).reshape(-1, *x.shape[-2:])  # (critics, B, in)
        n = len(self.weights)
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if detach_params:
                w, b = w.detach(), b.detach()
            x = torch.baddbmm(b.reshape(-1, *b.shape[-2:]), x, w.reshape(-1, *w.shape[-2:]))
            if i < n - 1:
                x = F.relu(x)
        return x.float().reshape(*lead, -1)


# ----------------------------------------------------------------------------- loss pieces (pure)
#
# Each works on one learner's tensors or on a population's, whose tensors carry a leading member
# axis: a population's loss is the sum of its members' losses, so each member's gradient is the
# one it would have alone.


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

    ``next_q`` has shape (2, B) (both target critics) or (B,) (already the minimum); with a
    population, (M, 2, B) and ``alpha`` of shape (M, 1).
    """
    if next_q.dim() == rew.dim() + 1:
        next_q = next_q.min(-2).values
    return rew + gamma * (1.0 - terminated) * (next_q - alpha * next_log_prob)


def critic_loss(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Sum over the critics (and members) of the mean squared TD error; ``q`` is (2, B), ``target`` (B,)."""
    return ((q - target.unsqueeze(-2)) ** 2).mean(-1).sum()


def actor_loss(q: torch.Tensor, log_prob: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """E[alpha log pi(a|s) - min_i Q_i(s, a)], ``q`` of shape (2, B) or (B,); summed over members."""
    if q.dim() == log_prob.dim() + 1:
        q = q.min(-2).values
    return (alpha * log_prob - q).mean(-1).sum()


def temperature_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """-E[log_alpha (log pi + target_entropy)]: raises alpha while the entropy is below target."""
    if log_alpha.dim() == 1:  # population: one temperature per member, (M,) against (M, B)
        log_alpha = log_alpha.unsqueeze(-1)
    return -(log_alpha * (log_prob.detach() + target_entropy)).mean(-1).sum()


# ----------------------------------------------------------------------------- optimizer


def _per_member(t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """A (M,) tensor shaped to broadcast against ``like`` of shape (M, ...)."""
    return t.reshape(t.shape[0], *([1] * (like.dim() - 1)))


class Adam:
    """Adam (Kingma & Ba, 2015; PyTorch's defaults, no weight decay) over a list of tensors.

    Written with ``torch._foreach_*`` ops and a tensor step count so that ``torch.compile``
    traces it into the update's graph (``torch.optim.Adam``'s fused kernel and ``zero_grad``
    break graphs). ``step(grads)`` takes the gradients explicitly (``torch.autograd.grad``), so
    no ``.grad`` fields are kept or zeroed. Matches ``torch.optim.Adam`` up to float rounding.

    With ``members=M`` every tensor has a leading member axis and each member keeps its own step
    count; ``step(grads, mask)`` then advances only the members where the bool ``mask`` (M,) is
    true and leaves the others' parameters and moments bit-for-bit unchanged.
    """

    def __init__(self, params, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8,
                 members: int | None = None) -> None:
        self.params = list(params)
        self.lr, self.betas, self.eps = float(lr), betas, float(eps)
        self.exp_avg = [torch.zeros_like(p, requires_grad=False) for p in self.params]
        self.exp_avg_sq = [torch.zeros_like(p, requires_grad=False) for p in self.params]
        shape = () if members is None else (members,)
        self.steps = torch.zeros(shape, dtype=torch.float32, device=self.params[0].device)

    @torch.no_grad()
    def step(self, grads: Sequence[torch.Tensor], mask: torch.Tensor | None = None) -> None:
        if mask is not None:
            return self._masked_step(list(grads), mask)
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

    def _masked_step(self, grads: list[torch.Tensor], mask: torch.Tensor) -> None:
        """The same step per member, selected by ``torch.where`` (NaN-safe for members left out)."""
        beta1, beta2 = self.betas
        self.steps.add_(mask.to(self.steps.dtype))
        step_size = self.lr / (1 - beta1**self.steps)  # (M,); inf for a member never stepped, discarded below
        bias_correction2_sqrt = (1 - beta2**self.steps).sqrt()
        for p, m, v, g in zip(self.params, self.exp_avg, self.exp_avg_sq, grads):
            keep = _per_member(mask, p)
            m_new = torch.lerp(m, g, 1 - beta1)
            v_new = torch.addcmul(v * beta2, g, g, value=1 - beta2)
            denom = v_new.sqrt() / _per_member(bias_correction2_sqrt, p) + self.eps
            p_new = p - _per_member(step_size, p) * (m_new / denom)
            m.copy_(torch.where(keep, m_new, m))
            v.copy_(torch.where(keep, v_new, v))
            p.copy_(torch.where(keep, p_new, p))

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


def _clone_tree(x: Any) -> Any:
    """A deep copy of nested dicts/lists of tensors (a snapshot that later updates cannot change)."""
    if isinstance(x, torch.Tensor):
        return x.detach().clone()
    if isinstance(x, dict):
        return {k: _clone_tree(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_clone_tree(v) for v in x)
    return x


class SAC:
    """Soft Actor-Critic with stacked twin critics and a (optionally compiled) one-function update.

    One learner. :class:`PopulationSAC` trains M of them at once with the same update function;
    both present the member interface (``members``, ``policy_actions``, ``random_actions``,
    ``store``, ``learn``, ``member_state_dict``) that :func:`train` drives.
    """

    members = 1

    def __init__(self, obs_dim: int, act_dim: int, config: SACConfig | None = None, seed: int = 0) -> None:
        config = SACConfig() if config is None else config
        self.config, self.obs_dim, self.act_dim, self.seed = config, int(obs_dim), int(act_dim), int(seed)
        self.device = resolve_device(config.device)
        keep_freed_memory()
        self.actor, self.qf, self.qf_target = self._init_networks(seed)
        self._setup_optimizers(members=None)
        self.buffer = ReplayBuffer(obs_dim, act_dim, config.buffer_size, self.device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)  # batch indices, policy noise
        self.np_rng = np.random.default_rng(seed)  # uniform warm-up actions
        self.num_updates = 0
        self._update_fn = torch.compile(self._update_step) if config.compile else self._update_step

    def _init_networks(self, seed: int) -> tuple[Actor, TwinQ, TwinQ]:
        """A learner's networks as ``seed`` makes them (global RNG left untouched); targets = critics."""
        cfg = self.config
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            actor = Actor(self.obs_dim, self.act_dim, cfg.hidden_sizes).to(self.device)
            qf = TwinQ(self.obs_dim, self.act_dim, cfg.hidden_sizes).to(self.device)
            qf_target = TwinQ(self.obs_dim, self.act_dim, cfg.hidden_sizes).to(self.device)
        qf_target.load_state_dict(qf.state_dict())
        qf_target.requires_grad_(False)
        return actor, qf, qf_target

    def _setup_optimizers(self, members: int | None) -> None:
        cfg = self.config
        self.actor_opt = Adam(self.actor.parameters(), lr=cfg.policy_lr, members=members)
        self.q_opt = Adam(self.qf.parameters(), lr=cfg.q_lr, members=members)
        self.autotune = cfg.alpha == "auto"
        init = cfg.init_alpha if self.autotune else max(float(cfg.alpha), 1e-30)
        shape = () if members is None else (members,)
        self.log_alpha = torch.full(shape, math.log(init), device=self.device, requires_grad=self.autotune)
        self.fixed_alpha = None if self.autotune else float(cfg.alpha)
        self.alpha_opt = Adam([self.log_alpha], lr=cfg.alpha_lr, members=members) if self.autotune else None
        self.target_entropy = float(-self.act_dim if cfg.target_entropy is None else cfg.target_entropy)
        self._online_params = list(self.qf.parameters())
        self._target_params = list(self.qf_target.parameters())

    # -- acting

    @property
    def alpha(self) -> float:
        return self.fixed_alpha if self.fixed_alpha is not None else float(self.log_alpha.detach().exp().mean())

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

    # -- the member interface of train(): rows are members, only the listed ones are touched

    def policy_actions(self, obs: np.ndarray, members: Sequence[int]) -> np.ndarray:
        """Stochastic policy actions, shape (M, act_dim), for obs (M, obs_dim); rows not listed are 0."""
        out = np.zeros((self.members, self.act_dim), dtype=np.float32)
        if 0 in members:
            out[0] = self.act(obs[0])
        return out

    def random_actions(self, members: Sequence[int]) -> np.ndarray:
        out = np.zeros((self.members, self.act_dim), dtype=np.float32)
        if 0 in members:
            out[0] = self.random_action()
        return out

    def store(self, i: int, obs: np.ndarray, act: np.ndarray, rew: float, next_obs: np.ndarray,
              terminated: bool) -> None:
        """Add one transition to member ``i``'s replay buffer."""
        self.buffer.add(obs, act, rew, next_obs, terminated)

    def learn(self, members: Sequence[int], relabel: Callable[[Batch], Batch] | None = None) -> None:
        """One gradient step of the listed members, each on a batch from its own buffer."""
        batch = self.sample_batch()
        self.update(relabel(batch) if relabel is not None else batch)

    def member_state_dict(self, i: int) -> dict[str, Any]:
        """A snapshot (deep copy) of member ``i``'s whole state, in the one-learner layout."""
        return _clone_tree(self.state_dict())

    def load_member_state_dict(self, i: int, d: dict[str, Any]) -> None:
        self.load_state_dict(d)

    @property
    def member_updates(self) -> list[int]:
        """Gradient steps each member has taken (one learner: ``[num_updates]``)."""
        return [self.num_updates]

    # -- learning

    def sample_batch(self) -> Batch:
        """``config.batch_size`` transitions from the replay buffer (agent's generator)."""
        return self.buffer.sample(self.config.batch_size, self.generator)

    def _update_noise(self, batch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
        shape = (batch_size, self.act_dim)
        return (torch.randn(shape, generator=self.generator, device=self.device),
                torch.randn(shape, generator=self.generator, device=self.device))

    def update(self, batch: Batch | None = None) -> dict[str, torch.Tensor]:
        """One gradient step of critics, actor, temperature and targets; returns detached tensors."""
        batch = self.sample_batch() if batch is None else Batch(*(t.detach() for t in batch))  # relabels carry no graph
        noise_next, noise_pi = self._update_noise(batch.obs.shape[-2])
        out = self._call_update(batch, noise_next, noise_pi, None)
        self.num_updates += 1
        return out

    def _call_update(self, batch: Batch, noise_next, noise_pi, mask) -> dict[str, torch.Tensor]:
        if self.config.compile:
            with torch._dynamo.config.patch(trace_autograd_ops=True):  # trace torch.autograd.grad into the graph
                return self._update_fn(*batch, noise_next, noise_pi, mask)
        return self._update_step(*batch, noise_next, noise_pi, mask)

    def _autocast(self):
        """bf16 autocast of the networks' products when ``config.dtype == 'bfloat16'``; fp32 otherwise."""
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.config.dtype == "bfloat16")

    def _update_step(self, obs, act, rew, next_obs, terminated, noise_next, noise_pi, mask=None) -> dict[str, torch.Tensor]:
        """The whole SAC gradient step, top to bottom (compiled as one function when configured).

        One learner's tensors are (B, ·); a population's are (M, B, ·), with ``mask`` (M,) naming
        the members that step (the others stay exactly as they were).
        """
        cfg = self.config
        if self.autotune:
            alpha = self.log_alpha.detach().exp()
            alpha = alpha.unsqueeze(-1) if alpha.dim() == 1 else alpha  # (M, 1) against (M, B)
        else:
            alpha = self.fixed_alpha

        # 1. soft Bellman target from the target critics; terminations mask the bootstrap
        with torch.no_grad(), self._autocast():
            next_act, next_log_prob = self.actor.sample(next_obs, noise_next)
            next_q = self.qf_target(next_obs, next_act)
        target = q_target(rew, terminated, next_q, next_log_prob, alpha, cfg.gamma).detach()

        # 2. critic step (both critics at once)
        with self._autocast():
            q = self.qf(obs, act)
        q_loss = critic_loss(q, target)
        self.q_opt.step(torch.autograd.grad(q_loss, self.q_opt.params), mask)

        # 3. actor step through the online critics (weights detached: no critic gradients)
        with self._autocast():
            pi_act, log_prob = self.actor.sample(obs, noise_pi)
            q_pi = self.qf(obs, pi_act, detach_params=True)
        pi_loss = actor_loss(q_pi, log_prob, alpha)
        self.actor_opt.step(torch.autograd.grad(pi_loss, self.actor_opt.params), mask)

        # 4. temperature step towards the target entropy
        if self.autotune:
            a_loss = temperature_loss(self.log_alpha, log_prob, self.target_entropy)
            self.alpha_opt.step(torch.autograd.grad(a_loss, self.alpha_opt.params), mask)
        else:
            a_loss = torch.zeros((), device=obs.device)

        # 5. Polyak update of the target critics, one fused op
        with torch.no_grad():
            if mask is None:
                torch._foreach_lerp_(self._target_params, self._online_params, cfg.tau)
            else:
                for t, o in zip(self._target_params, self._online_params):
                    t.copy_(torch.where(_per_member(mask, t), torch.lerp(t, o, cfg.tau), t))

        members = obs.shape[:-2]  # () alone, (M,) for a population: losses are member means
        scale = 1.0 / obs.shape[0] if members else 1.0
        return {
            "q_loss": q_loss.detach() * scale,
            "actor_loss": pi_loss.detach() * scale,
            "alpha_loss": a_loss.detach() * scale,
            "alpha": self.log_alpha.detach().exp() if self.autotune else torch.full(members, alpha, device=obs.device),
            "entropy": -log_prob.detach().mean(-1),
            "q_mean": q.detach().flatten(-2).mean(-1),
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


class PopulationSAC(SAC):
    """M independent SAC learners advanced together: stacked weights, one batched, compiled update.

    Member ``i`` has its own weights, Adam moments and step count, temperature, replay buffer,
    ``torch.Generator`` and numpy generator, all as ``SAC(obs_dim, act_dim, config, seed=seeds[i])``
    would have them, and it draws its random numbers in the same order. Its trajectory is
    therefore the one-learner trajectory up to float rounding (batched products round
    differently from single ones); ``tests/test_population.py`` shows it for M = 4.

    What is shared is only the arithmetic: the M actors are one :class:`StackedActor`, the M twin
    critics one stacked :class:`TwinQ` (``(M, 2, in, out)`` weights), so each layer of the update is
    one batched product for all members and ``torch.compile`` fuses the rest. A member can be
    left out of a step (``learn(members)``): it is computed but not applied.
    """

    def __init__(self, obs_dim: int, act_dim: int, config: SACConfig | None = None,
                 seeds: Sequence[int] = (0,)) -> None:
        config = SACConfig() if config is None else config
        seeds = [int(s) for s in seeds]
        if len(seeds) < 1:
            raise ValueError("PopulationSAC needs at least one seed (one member per seed)")
        self.config, self.obs_dim, self.act_dim, self.seeds = config, int(obs_dim), int(act_dim), seeds
        self.seed, self.members = seeds[0], len(seeds)
        self.device = resolve_device(config.device)
        keep_freed_memory()
        solo = [self._init_networks(s) for s in seeds]
        self._actor_keys = list(solo[0][0].state_dict())
        self.actor = StackedActor([s[0] for s in solo]).to(self.device)
        self.qf = TwinQ.stack([s[1] for s in solo]).to(self.device)
        self.qf_target = TwinQ.stack([s[2] for s in solo]).to(self.device)
        self.qf_target.requires_grad_(False)
        self._setup_optimizers(members=self.members)
        self.buffers, self._storage = ReplayBuffer.stacked(self.members, obs_dim, act_dim, config.buffer_size,
                                                           self.device)
        self.generators = [torch.Generator(device=self.device).manual_seed(s) for s in seeds]
        self.np_rngs = [np.random.default_rng(s) for s in seeds]
        self._member_updates = [0] * self.members
        self.num_updates = 0  # population steps (each advances the members it lists)
        self._all = torch.ones(self.members, dtype=torch.bool, device=self.device)
        self._update_fn = torch.compile(self._update_step) if config.compile else self._update_step

    # -- acting

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False, members: Sequence[int] | None = None) -> np.ndarray:
        """Actions (M, act_dim) for obs (M, obs_dim), each member acting on its row.

        Stochastic actions draw noise from the generators of ``members`` only (default: all);
        rows of other members are their deterministic actions.
        """
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device).reshape(self.members, 1, -1)
        mean, log_std = self.actor(o)
        u = mean.clone()
        if not deterministic:
            for i in range(self.members) if members is None else members:
                noise = torch.randn(mean.shape[1:], generator=self.generators[i], device=self.device)
                u[i] = mean[i] + log_std[i].exp() * noise
        return torch.tanh(u)[:, 0].cpu().numpy()

    def policy_actions(self, obs: np.ndarray, members: Sequence[int]) -> np.ndarray:
        return self.act(obs, members=members)

    def random_actions(self, members: Sequence[int]) -> np.ndarray:
        out = np.zeros((self.members, self.act_dim), dtype=np.float32)
        for i in members:
            out[i] = self.np_rngs[i].uniform(-1.0, 1.0, self.act_dim).astype(np.float32)
        return out

    def store(self, i: int, obs, act, rew, next_obs, terminated) -> None:
        self.buffers[i].add(obs, act, rew, next_obs, terminated)

    # -- learning

    def sample_batch(self, members: Sequence[int] | None = None) -> Batch:
        """A (M, B, ·) batch: each listed member's from its buffer and generator, slot 0 for the rest."""
        members = range(self.members) if members is None else members
        B = self.config.batch_size
        idx = torch.zeros(self.members, B, dtype=torch.long, device=self.device)
        for i in members:  # the draw ReplayBuffer.sample makes, from the member's own generator
            size = self.buffers[i].size
            if size == 0:
                raise ValueError(f"cannot sample from member {i}'s empty ReplayBuffer")
            idx[i] = torch.randint(0, size, (B,), generator=self.generators[i], device=self.device)
        rows = torch.arange(self.members, device=self.device).unsqueeze(1)
        return Batch(*(self._storage[k][rows, idx] for k in ReplayBuffer.FIELDS))

    def learn(self, members: Sequence[int], relabel: Callable[[Batch], Batch] | None = None) -> None:
        batch = self.sample_batch(members)
        self.update(relabel(batch) if relabel is not None else batch, members)

    def update(self, batch: Batch | None = None, members: Sequence[int] | None = None) -> dict[str, torch.Tensor]:
        """One step of the listed members (default: all), on ``batch`` (M, B, ·) or on fresh samples."""
        members = list(range(self.members)) if members is None else list(members)
        batch = self.sample_batch(members) if batch is None else Batch(*(t.detach() for t in batch))
        shape = batch.obs.shape[1:-1] + (self.act_dim,)
        noise = torch.zeros(2, self.members, *shape, device=self.device)
        for i in members:  # the order one learner draws them in: next-action noise, then policy noise
            for k in range(2):
                noise[k, i] = torch.randn(shape, generator=self.generators[i], device=self.device)
        mask = self._all if len(members) == self.members else torch.zeros_like(self._all).index_fill_(
            0, torch.as_tensor(members, dtype=torch.long, device=self.device), True)
        out = self._call_update(batch, noise[0], noise[1], mask)
        self.num_updates += 1
        for i in members:
            self._member_updates[i] += 1
        return out

    # -- one member in the one-learner layout

    def member_state_dict(self, i: int) -> dict[str, Any]:
        """Member ``i``'s state exactly as :meth:`SAC.state_dict` lays it out (loadable into a ``SAC``)."""
        sa = self.actor
        actor_params = list(sa.parameters())

        def opt(o: Adam, actor: bool) -> dict[str, Any]:
            pick = (lambda ts: sa.member_tensors(ts, i)) if actor else (lambda ts: [t[i].clone() for t in ts])
            return {"exp_avg": pick(o.exp_avg), "exp_avg_sq": pick(o.exp_avg_sq), "steps": o.steps[i].clone(),
                    "lr": o.lr, "betas": list(o.betas), "eps": o.eps}

        twin = lambda m: {k: v[i].detach().clone() for k, v in m.state_dict().items()}  # noqa: E731
        return {
            "actor": dict(zip(self._actor_keys, sa.member_tensors([p.detach() for p in actor_params], i))),
            "qf": twin(self.qf), "qf_target": twin(self.qf_target),
            "actor_opt": opt(self.actor_opt, True), "q_opt": opt(self.q_opt, False),
            "alpha_opt": opt(self.alpha_opt, False) if self.alpha_opt is not None else {},
            "log_alpha": self.log_alpha.detach()[i].clone(),
            "buffer": self.buffers[i].state_dict(),
            "generator": self.generators[i].get_state(),
            "np_rng": _np_rng_state(self.np_rngs[i]),
            "num_updates": self._member_updates[i],
        }

    def load_member_state_dict(self, i: int, d: dict[str, Any]) -> None:
        """Write a one-learner state (from :meth:`member_state_dict` or :meth:`SAC.state_dict`) into member ``i``."""
        sa = self.actor
        with torch.no_grad():
            sa.set_member_tensors(list(sa.parameters()), i, [d["actor"][k] for k in self._actor_keys])
            for mod, key in ((self.qf, "qf"), (self.qf_target, "qf_target")):
                for name, t in mod.state_dict().items():
                    t[i].copy_(d[key][name])
            for o, key, actor in ((self.actor_opt, "actor_opt", True), (self.q_opt, "q_opt", False),
                                  (self.alpha_opt, "alpha_opt", False)):
                if o is None:
                    continue
                for mine, theirs in ((o.exp_avg, d[key]["exp_avg"]), (o.exp_avg_sq, d[key]["exp_avg_sq"])):
                    if actor:
                        sa.set_member_tensors(mine, i, theirs)
                    else:
                        for t, s in zip(mine, theirs):
                            t[i].copy_(s)
                o.steps[i] = d[key]["steps"]
            self.log_alpha[i] = d["log_alpha"]
        self.buffers[i].load_state_dict(d["buffer"])
        self.generators[i].set_state(d["generator"].cpu())
        _np_rng_load(self.np_rngs[i], d["np_rng"])
        self._member_updates[i] = int(d["num_updates"])

    @property
    def member_updates(self) -> list[int]:
        return list(self._member_updates)

    def member(self, i: int) -> SAC:
        """Member ``i`` as a one-learner :class:`SAC` (eager; a copy, later training does not change it)."""
        solo = SAC(self.obs_dim, self.act_dim, replace(self.config, compile=False), seed=self.seeds[i])
        solo.load_state_dict(self.member_state_dict(i))
        return solo

    def state_dict(self) -> dict[str, Any]:
        return {"members": [self.member_state_dict(i) for i in range(self.members)], "num_updates": self.num_updates}

    def load_state_dict(self, d: dict[str, Any]) -> None:
        if len(d["members"]) != self.members:
            raise ValueError(f"checkpoint has {len(d['members'])} members, this population {self.members}")
        for i, m in enumerate(d["members"]):
            self.load_member_state_dict(i, m)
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
    """What :func:`train` reports (for a population: one per member); ``episodes`` has one dict per finished episode."""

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
    return _train_loop([env], agent, total_steps, [seed], relabel=relabel, extra_state=extra_state,
                       checkpoint_path=checkpoint_path, checkpoint_every=checkpoint_every,
                       episode_info_keys=episode_info_keys, progress=progress, postfix=postfix, stop=[stop])[0]


def train_population(envs: Sequence[gym.Env], agent: PopulationSAC, total_steps: int, *,
                     checkpoint_path: str | Path | None = None, checkpoint_every: int = 10_000,
                     episode_info_keys: Sequence[str] = ("success",), progress: str | None = None,
                     stop: Callable[[list[dict]], bool] | Sequence[Callable | None] | None = None,
                     relabel: Callable[[Batch], Batch] | None = None) -> list[TrainResult]:
    """:func:`train` for a population: member ``i`` learns on ``envs[i]`` with seed ``agent.seeds[i]``.

    Every member follows :func:`train`'s rules on its own: its own step and episode counters,
    warm-up, episode seeds ``episode_seed(agent.seeds[i], e)`` and ``stop`` (one callable for all,
    or one per member). The members step their envs together and one batched gradient step serves
    all members past their warm-up; a member that stopped is left out of every later step. A
    checkpoint holds, for each member, a snapshot taken at that member's own first episode end
    after every ``checkpoint_every`` of its steps, so members whose episodes end at different
    steps resume exactly too. ``relabel`` sees the stacked (M, B, ·) batch.
    """
    if len(envs) != agent.members:
        raise ValueError(f"train_population: {len(envs)} envs for a population of {agent.members} members")
    stops = list(stop) if isinstance(stop, (list, tuple)) else [stop] * agent.members
    return _train_loop(list(envs), agent, total_steps, agent.seeds, relabel=relabel, checkpoint_path=checkpoint_path,
                       checkpoint_every=checkpoint_every, episode_info_keys=episode_info_keys, progress=progress,
                       stop=stops)


@dataclass
class _Member:
    """One learner's place in the loop: its env, counters, episodes and last checkpoint snapshot."""

    env: gym.Env
    space: gym.spaces.Box
    seed: int
    stop: Callable[[list[dict]], bool] | None
    episodes: list[dict] = field(default_factory=list)
    step: int = 0
    episode: int = 0
    snapshot: dict | None = None
    live: bool = True
    obs: Any = None
    ep_return: float = 0.0
    ep_length: int = 0


def _train_loop(envs: list[gym.Env], agent: SAC, total_steps: int, seeds: Sequence[int], *,
                relabel, checkpoint_path, checkpoint_every: int, episode_info_keys: Sequence[str],
                progress: str | None, stop: list, extra_state: dict[str, Any] | None = None,
                postfix: Callable[[], dict] | None = None) -> list[TrainResult]:
    """The one SAC training loop, for one learner or a population (see :func:`train`)."""
    if total_steps < 0:
        raise ValueError(f"total_steps must be >= 0, got {total_steps!r}")
    if checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be >= 1, got {checkpoint_every!r}")
    extra_state = extra_state or {}
    if extra_state and agent.members != 1:
        raise ValueError("extra_state is checkpointed with a single learner's snapshot; use it with one member")
    cfg = agent.config
    members = []
    for env, seed, st in zip(envs, seeds, stop):
        space = check_box_action_space(env)
        if space.shape != (agent.act_dim,):
            raise ValueError(f"env action shape {space.shape} does not match agent act_dim={agent.act_dim}")
        members.append(_Member(env, space, int(seed), st))
    checkpoint_path = Path(checkpoint_path) if checkpoint_path is not None else None

    def checkpoint(which: Sequence[int]) -> None:
        """Snapshot the members in ``which`` (deep copies) and write every member's latest snapshot."""
        if checkpoint_path is None:
            return
        for i in which:
            m = members[i]
            m.snapshot = {"agent": agent.member_state_dict(i), "episodes": [dict(e) for e in m.episodes],
                          "step": m.step, "episode": m.episode,
                          "extra": {k: _clone_tree(o.state_dict()) for k, o in extra_state.items()}}
        save_torch(checkpoint_path, {"members": [m.snapshot for m in members]})

    if checkpoint_path is not None and checkpoint_path.exists():
        ck = load_torch(checkpoint_path, map_location=agent.device)
        if "members" not in ck:
            raise ValueError(f"checkpoint {checkpoint_path} was written by an older ist.sac (no per-member "
                             "snapshots); delete it to start this run over")
        if len(ck["members"]) != len(members):
            raise ValueError(f"checkpoint {checkpoint_path} holds {len(ck['members'])} members, not {len(members)}")
        for i, (m, snap) in enumerate(zip(members, ck["members"])):
            if snap is None:
                continue
            agent.load_member_state_dict(i, snap["agent"])
            for name, obj in extra_state.items():
                obj.load_state_dict(snap["extra"][name])
            m.episodes, m.step, m.episode, m.snapshot = list(snap["episodes"]), int(snap["step"]), int(snap["episode"]), snap

    def done(m: _Member) -> bool:
        return m.step >= total_steps or (m.stop is not None and bool(m.episodes) and m.stop(m.episodes))

    results = [TrainResult(episodes=m.episodes, steps=m.step) for m in members]
    for m in members:
        m.live = not done(m)
    if not any(m.live for m in members):  # a finished checkpoint: nothing to do
        for i, (m, r) in enumerate(zip(members, results)):
            r.updates = agent.member_updates[i]
            r.final_return = _final_return(m.episodes)
        return results
    bar = None
    if progress is not None:
        from tqdm.auto import tqdm

        bar = tqdm(total=total_steps * len(members), initial=sum(m.step for m in members), desc=progress,
                   unit="step", dynamic_ncols=True)

    t_start = time.perf_counter()
    t_first_update, compile_seconds, update_calls = None, 0.0, 0
    steps_at_start = [m.step for m in members]
    next_checkpoint = [(m.step // checkpoint_every + 1) * checkpoint_every for m in members]
    for m in members:
        if m.live:
            m.obs, _ = m.env.reset(seed=episode_seed(m.seed, m.episode))
    last_shown = 0
    try:
        while any(m.live for m in members):
            live = [i for i, m in enumerate(members) if m.live]
            warm = [i for i in live if members[i].step < cfg.learning_starts]
            acting = [i for i in live if members[i].step >= cfg.learning_starts]
            actions = agent.random_actions(warm) if warm else None
            if acting:
                obs = np.stack([m.obs if m.obs is not None else np.zeros(agent.obs_dim) for m in members])
                pol = agent.policy_actions(obs, acting)
                actions = pol if actions is None else np.where(np.isin(np.arange(len(members)), acting)[:, None],
                                                               pol, actions)
            infos = {}
            for i in live:
                m = members[i]
                a = actions[i]
                next_obs, reward, terminated, truncated, info = m.env.step(_to_env_action(a, m.space))
                agent.store(i, m.obs, a, float(reward), next_obs, bool(terminated))
                m.obs = next_obs
                m.step += 1
                m.ep_return += float(reward)
                m.ep_length += 1
                infos[i] = (terminated or truncated, info)

            learners = [i for i in live if members[i].step > cfg.learning_starts]
            if learners:
                for _ in range(cfg.updates_per_step):
                    if t_first_update is None:
                        t_first_update = time.perf_counter()
                        agent.learn(learners, relabel)
                        compile_seconds = time.perf_counter() - t_first_update
                    else:
                        agent.learn(learners, relabel)
                    update_calls += 1

            for i in live:
                m = members[i]
                ended, info = infos[i]
                if ended:
                    ep = {"episode": m.episode, "step": m.step, "return": m.ep_return, "length": m.ep_length}
                    for k in episode_info_keys:
                        v = info.get(k, 0)
                        if isinstance(v, (bool, np.bool_)):
                            ep[k] = int(v)
                        elif isinstance(v, (int, float, np.number)):
                            ep[k] = float(v)
                        else:  # plain containers only, so the checkpoint loads with weights_only=True
                            ep[k] = np.asarray(v).tolist()
                    m.episodes.append(ep)
                    m.episode += 1
                    if m.step >= next_checkpoint[i]:
                        checkpoint([i])
                        next_checkpoint[i] = (m.step // checkpoint_every + 1) * checkpoint_every
                    if m.stop is not None and m.stop(m.episodes):
                        m.live = False
                        continue
                    m.obs, _ = m.env.reset(seed=episode_seed(m.seed, m.episode))
                    m.ep_return, m.ep_length = 0.0, 0
                if m.step >= total_steps:
                    m.live = False

            if bar is not None:
                n = sum(m.step for m in members)
                if n - last_shown >= 1000 or not any(m.live for m in members):
                    bar.update(n - bar.n)
                    last_shown = n
                    rets = [_final_return(m.episodes) for m in members if m.episodes]
                    shown = {"ret10": f"{np.mean(rets):.1f}" if rets else "nan", "alpha": f"{agent.alpha:.3g}"}
                    if len(members) > 1:
                        shown["live"] = f"{sum(m.live for m in members)}/{len(members)}"
                    if postfix is not None:
                        shown.update(postfix())
                    bar.set_postfix(shown, refresh=False)
        checkpoint(range(len(members)))
    finally:
        if bar is not None:
            bar.close()

    t_end = time.perf_counter()
    seconds = t_end - t_start
    rate = 0.0
    if t_first_update is not None and update_calls > 1:  # exclude the first (compiling) update from the rate
        rate = (update_calls - 1) / max(t_end - t_first_update - compile_seconds, 1e-9)
    for i, (m, r) in enumerate(zip(members, results)):
        r.steps, r.episodes = m.step, m.episodes
        r.updates = agent.member_updates[i]
        r.seconds, r.compile_seconds, r.updates_per_s = seconds, compile_seconds, rate
        r.steps_per_s = (m.step - steps_at_start[i]) / max(seconds, 1e-9)
        r.final_return = _final_return(m.episodes)
    return results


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
    p.add_argument("--dtype", default="float32", choices=["float32", "bfloat16"],
                   help="precision of the update's matrix products (bfloat16 = autocast)")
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
                    target_entropy=args.target_entropy, compile=not args.no_compile, device=args.device,
                    dtype=args.dtype)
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
           "compile": cfg.compile, "dtype": cfg.dtype, "device": str(agent.device),
           "threads": torch.get_num_threads()}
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
