"""The hyperparameters of the SAC agent, and the process and device settings it runs with."""

from __future__ import annotations

import ctypes
import math
import sys
from dataclasses import dataclass

import torch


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
