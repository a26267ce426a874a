"""Transitions: the :class:`Batch` of one gradient step and the preallocated :class:`ReplayBuffer`."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch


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
