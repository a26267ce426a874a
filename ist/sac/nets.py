"""The networks: a tanh-Gaussian actor, M actors stacked, and twin Q critics stacked into one module.

Stacked networks hold their layers as weights ``(..., in, out)`` and biases ``(..., 1, out)`` and
apply them with ``torch.baddbmm``, so both critics (and the networks of M learners) cost one
batched product per layer. Under bf16 autocast the hidden layers run in bf16 but every output
layer (the critics' last product, the actors' mean and log-std heads) runs in fp32 outside
autocast (:func:`fp32_baddbmm`): a bf16 Q value near 1,000 would sit on a grid of steps of 4
(of 8 from 1,024 to 2,048). In fp32 those layers are the same ops as before, bit for bit.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F

LOG_STD_MIN = -5.0
LOG_STD_MAX = 2.0


def mlp(sizes: Sequence[int]) -> nn.Sequential:
    """Linear layers of the given widths with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def fp32_baddbmm(b: torch.Tensor, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """``b + x @ w`` (batched) in fp32 outside autocast: an output layer keeps fp32 resolution under bf16.

    Its inputs may be bf16 (the hidden layers under autocast); the product, sum and result are
    fp32. The output layers are 256 -> 1 or 256 -> 2 act_dim. With fp32 inputs it is exactly
    ``torch.baddbmm(b, x, w)``. A single output from bf16 inputs (the critics under autocast) is
    a multiply and a sum instead, which ``torch.compile`` fuses with the cast: an fp32 product
    would first write x out in fp32, about 6 % of a compiled bf16 population update (M = 3).
    """
    with torch.autocast(x.device.type, enabled=False):
        if x.dtype == torch.float32 or w.shape[-1] != 1:
            return torch.baddbmm(b.float(), x.float(), w.float())
        return (x.float() * w.float().transpose(-1, -2)).sum(-1, keepdim=True) + b.float()


def squash_log_std(raw: torch.Tensor) -> torch.Tensor:
    """Smooth clamp of a raw log-std into [LOG_STD_MIN, LOG_STD_MAX] (CleanRL's tanh form)."""
    return LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(raw) + 1)


def squashed_sample(mean: torch.Tensor, log_std: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Reparameterised action ``tanh(mean + std * noise)`` and its log-probability (summed over actions)."""
    u = mean + log_std.exp() * noise
    return torch.tanh(u), tanh_gaussian_log_prob(u, mean, log_std)


def tanh_gaussian_log_prob(u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log pi(tanh(u)) for u ~ N(mean, exp(log_std)^2), summed over the last (action) dimension.

    Normal log-density of u minus sum log(1 - tanh(u)^2), the latter in the stable form
    ``2 (log 2 - u - softplus(-2 u))``.
    """
    normal = -0.5 * ((u - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    log_det = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    return (normal - log_det).sum(-1)


class Actor(nn.Module):
    """Tanh-squashed diagonal Gaussian policy; ``forward`` gives the pre-squash mean and log-std."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int]) -> None:
        super().__init__()
        self.trunk = nn.Sequential(mlp([obs_dim, *hidden_sizes]), nn.ReLU())
        self.mean = nn.Linear(hidden_sizes[-1], act_dim)
        self.log_std = nn.Linear(hidden_sizes[-1], act_dim)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.trunk(obs)
        with torch.autocast(h.device.type, enabled=False):  # the heads in fp32, also under autocast
            h = h.float()
            return self.mean(h), squash_log_std(self.log_std(h))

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
            for layer in zip(*linears, strict=True):
                self.weights.append(nn.Parameter(torch.stack([lin.weight.T for lin in layer]).contiguous()))
                self.biases.append(nn.Parameter(torch.stack([lin.bias[None] for lin in layer]).contiguous()))
            self.weights.append(nn.Parameter(torch.stack([torch.cat([a.mean.weight, a.log_std.weight]).T
                                                          for a in actors]).contiguous()))
            self.biases.append(nn.Parameter(torch.stack([torch.cat([a.mean.bias, a.log_std.bias])[None]
                                                         for a in actors]).contiguous()))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = obs
        n = len(self.weights)
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if i < n - 1:
                x = F.relu(torch.baddbmm(b, x, w))
            else:  # the mean and log-std heads, in fp32 also under autocast
                x = fp32_baddbmm(b, x, w)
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
        for w, b in zip(ws[:-1], bs[:-1], strict=True):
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
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(fan_in)
            self.weights.append(nn.Parameter(torch.empty(critics, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(critics, 1, fan_out).uniform_(-bound, bound)))

    @classmethod
    def stack(cls, twins: Sequence["TwinQ"]) -> "TwinQ":
        """The twins of several learners as one module (leading member axis on every parameter)."""
        out = cls.__new__(cls)
        nn.Module.__init__(out)
        with torch.no_grad():
            out.weights = nn.ParameterList([nn.Parameter(torch.stack(ws)) for ws in zip(*(t.weights for t in twins), strict=True)])
            out.biases = nn.ParameterList([nn.Parameter(torch.stack(bs)) for bs in zip(*(t.biases for t in twins), strict=True)])
        return out

    def forward(self, obs: torch.Tensor, act: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        lead = self.weights[0].shape[:-2]  # (2,) alone, (M, 2) for a population
        x = torch.cat([obs, act], dim=-1)  # (B, in) or (M, B, in)
        x = x.unsqueeze(-3).expand(*lead, *x.shape[-2:]).reshape(-1, *x.shape[-2:])  # (critics, B, in)
        n = len(self.weights)
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if detach_params:
                w, b = w.detach(), b.detach()
            b, w = b.reshape(-1, *b.shape[-2:]), w.reshape(-1, *w.shape[-2:])
            if i < n - 1:
                x = F.relu(torch.baddbmm(b, x, w))
            else:  # the Q values, in fp32 also under autocast
                x = fp32_baddbmm(b, x, w)
        return x.reshape(*lead, -1)
