"""The one-learner agent :class:`SAC`: networks, optimizers, buffer, generators and the update.

:meth:`SAC._update_step` is the whole gradient step, top to bottom; :class:`PopulationSAC`
(``ist.sac.population``) runs the same function on stacked tensors.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

import numpy as np
import torch

from ist.sac.buffer import Batch, ReplayBuffer
from ist.sac.config import SACConfig, keep_freed_memory, resolve_device
from ist.sac.losses import actor_loss, critic_loss, q_target, temperature_loss
from ist.sac.nets import Actor, TwinQ
from ist.sac.optim import Adam, _per_member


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

    def store_many(self, members: Sequence[int], obs, act, rew, next_obs, terminated) -> None:
        """One transition for each listed member: row ``r`` of every array belongs to ``members[r]``."""
        for r, i in enumerate(members):
            self.store(i, obs[r], act[r], rew[r], next_obs[r], terminated[r])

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

    def set_active(self, members: Sequence[int]) -> None:
        """Which members to compute (:meth:`PopulationSAC.set_active`); one learner is always computed."""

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
                for t, o in zip(self._target_params, self._online_params, strict=True):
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


def _np_rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """A numpy Generator's state as plain ints/strings (loadable with weights_only=True)."""
    s = rng.bit_generator.state
    return {"bit_generator": s["bit_generator"], "state": str(s["state"]["state"]), "inc": str(s["state"]["inc"]),
            "has_uint32": int(s["has_uint32"]), "uinteger": int(s["uinteger"])}


def _np_rng_load(rng: np.random.Generator, d: dict[str, Any]) -> None:
    rng.bit_generator.state = {"bit_generator": d["bit_generator"],
                               "state": {"state": int(d["state"]), "inc": int(d["inc"])},
                               "has_uint32": int(d["has_uint32"]), "uinteger": int(d["uinteger"])}
