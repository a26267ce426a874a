"""M independent SAC learners trained as one: :class:`PopulationSAC`."""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable, Sequence

import numpy as np
import torch

from ist.sac.agent import SAC, _clone_tree, _np_rng_load, _np_rng_state
from ist.sac.buffer import Batch, ReplayBuffer
from ist.sac.config import SACConfig, keep_freed_memory, resolve_device
from ist.sac.nets import StackedActor, TwinQ
from ist.sac.optim import Adam


def slot_count(members: int, active: int) -> int:
    """The slots a padded population of ``members`` computes for ``active`` members: few sizes, under 2x the work.

    All ``members`` while more than half are active (a full population is never padded), below that
    the power of two at or above ``active``: 9 members take 9, 4, 2 or 1 slots, so a population whose
    members finish one by one compiles its update ``2 + ceil(log2(members // 2))`` times (2 or more members).
    """
    if not 1 <= active <= members:
        raise ValueError(f"slot_count: active must be in 1..{members}, got {active}")
    return members if 2 * active > members else 1 << (active - 1).bit_length()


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

    A member that will not step again (its run is done) is set aside with :meth:`set_active`: the
    stacked tensors then hold the active members (slot ``s`` holds member ``self._held[s]``), so the
    update's products shrink with them, and the others' networks and optimizer state wait,
    unchanged, until they are active again. Replay buffers, generators and counters stay per member
    and are never moved. Every public method takes the population's member indices, whatever the
    slots are; a member's arithmetic is its own at any number of active members
    (``tests/test_population.py`` checks it byte for byte).

    ``torch.compile`` compiles the update once per number of slots, so with ``pad`` (default: when
    compiled) the slots come in a few sizes only, :func:`slot_count`'s (9 members: 9, 4, 2, 1): the
    slots beyond the active members hold set-aside members as padding, computed but never applied,
    like a member left out of a step. Padding draws no random numbers (its batch rows are its
    transition 0, its noise 0), and no reduction crosses members (a population's losses are sums of
    its members' losses), so an active member steps exactly as without padding (byte for byte in eager
    mode, ``tests/test_population.py``; compiled, the kernels of another slot count may round differently).
    """

    def __init__(self, obs_dim: int, act_dim: int, config: SACConfig | None = None,
                 seeds: Sequence[int] = (0,), pad: bool | None = None) -> None:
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
        self._held = list(range(self.members))  # slot s of every stacked tensor holds member _held[s]
        self._live = list(self._held)  # the active members: _held less the padding
        self.pad = bool(config.compile) if pad is None else bool(pad)
        self._slot = {i: i for i in self._held}
        self._parked: dict[int, dict[str, Any]] = {}  # set-aside members' networks and optimizer state
        self._all = torch.ones(self.members, dtype=torch.bool, device=self.device)
        self._update_fn = torch.compile(self._update_step) if config.compile else self._update_step

    # -- acting

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False, members: Sequence[int] | None = None) -> np.ndarray:
        """Actions (M, act_dim) for obs (M, obs_dim), each member acting on its row.

        Stochastic actions draw noise from the generators of ``members`` only (default: every active
        member); rows of other active members are their deterministic actions, rows of members set
        aside (:meth:`set_active`) are 0.
        """
        held = self._held
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32)[held], device=self.device).reshape(len(held), 1, -1)
        mean, log_std = self.actor(o)
        u = mean.clone()
        if not deterministic:
            for i in self._live if members is None else members:
                s = self._slot_of(i)
                noise = torch.randn(mean.shape[1:], generator=self.generators[i], device=self.device)
                u[s] = mean[s] + log_std[s].exp() * noise
        out = np.zeros((self.members, self.act_dim), dtype=np.float32)
        live = [self._slot[i] for i in self._live]
        out[self._live] = torch.tanh(u)[live, 0].cpu().numpy()
        return out

    def policy_actions(self, obs: np.ndarray, members: Sequence[int]) -> np.ndarray:
        return self.act(obs, members=members)

    def random_actions(self, members: Sequence[int]) -> np.ndarray:
        out = np.zeros((self.members, self.act_dim), dtype=np.float32)
        for i in members:
            out[i] = self.np_rngs[i].uniform(-1.0, 1.0, self.act_dim).astype(np.float32)
        return out

    def store(self, i: int, obs, act, rew, next_obs, terminated) -> None:
        self.buffers[i].add(obs, act, rew, next_obs, terminated)

    def store_many(self, members: Sequence[int], obs, act, rew, next_obs, terminated) -> None:
        """One transition for each listed member (rows of the arrays), one indexed write per field.

        Stores exactly what :meth:`store` would, member by member.
        """
        rows = torch.as_tensor(list(members), dtype=torch.long, device=self.device)
        slots = torch.as_tensor([self.buffers[i].ptr for i in members], dtype=torch.long, device=self.device)
        for k, v in zip(ReplayBuffer.FIELDS, (obs, act, rew, next_obs, terminated), strict=True):
            self._storage[k][rows, slots] = torch.as_tensor(np.asarray(v, dtype=np.float32), device=self.device)
        for i in members:
            buf = self.buffers[i]
            buf.ptr = (buf.ptr + 1) % buf.capacity
            buf.size = min(buf.size + 1, buf.capacity)

    # -- learning

    def sample_batch(self, members: Sequence[int] | None = None) -> Batch:
        """A (slots, B, ·) batch: each listed member's from its buffer and generator, transition 0 for the other slots."""
        members = self._live if members is None else members
        B = self.config.batch_size
        idx = torch.zeros(len(self._held), B, dtype=torch.long, device=self.device)
        for i in members:  # the draw ReplayBuffer.sample makes, from the member's own generator
            size = self.buffers[i].size
            if size == 0:
                raise ValueError(f"cannot sample from member {i}'s empty ReplayBuffer")
            idx[self._slot_of(i)] = torch.randint(0, size, (B,), generator=self.generators[i], device=self.device)
        rows = torch.as_tensor(self._held, dtype=torch.long, device=self.device).unsqueeze(1)
        return Batch(*(self._storage[k][rows, idx] for k in ReplayBuffer.FIELDS))

    def learn(self, members: Sequence[int], relabel: Callable[[Batch], Batch] | None = None) -> None:
        batch = self.sample_batch(members)
        self.update(relabel(batch) if relabel is not None else batch, members)

    def update(self, batch: Batch | None = None, members: Sequence[int] | None = None) -> dict[str, torch.Tensor]:
        """One step of the listed members (default: the active ones), on ``batch`` (slots, B, ·) or fresh samples."""
        members = list(self._live) if members is None else list(members)
        slots = [self._slot_of(i) for i in members]
        batch = self.sample_batch(members) if batch is None else Batch(*(t.detach() for t in batch))
        shape = batch.obs.shape[1:-1] + (self.act_dim,)
        noise = torch.zeros(2, len(self._held), *shape, device=self.device)
        for i, s in zip(members, slots, strict=True):  # one learner's order: next-action noise, then policy noise
            for k in range(2):
                noise[k, s] = torch.randn(shape, generator=self.generators[i], device=self.device)
        mask = self._all if len(members) == len(self._held) else torch.zeros_like(self._all).index_fill_(
            0, torch.as_tensor(slots, dtype=torch.long, device=self.device), True)
        out = self._call_update(batch, noise[0], noise[1], mask)
        self.num_updates += 1
        for i in members:
            self._member_updates[i] += 1
        return out

    # -- which members are computed

    def _slot_of(self, i: int) -> int:
        if i not in self._slot or i not in self._live:  # padding is set aside too
            raise ValueError(f"member {i} is set aside (PopulationSAC.set_active): it cannot act or learn")
        return self._slot[i]

    def _stacked(self) -> list[tuple[Callable[[], torch.Tensor], Callable[[torch.Tensor], None]]]:
        """(get, set) of every tensor with a member axis: weights, targets, Adam moments and steps, temperature."""
        out = []
        for p in [*self.actor.parameters(), *self.qf.parameters(), *self.qf_target.parameters(), self.log_alpha]:
            out.append((lambda p=p: p.data, lambda t, p=p: setattr(p, "data", t)))  # the same object: optimizers keep it
        for o in (self.actor_opt, self.q_opt, self.alpha_opt):
            if o is None:
                continue
            for moments in (o.exp_avg, o.exp_avg_sq):
                for k in range(len(moments)):
                    out.append((lambda m=moments, k=k: m[k], lambda t, m=moments, k=k: m.__setitem__(k, t)))
            out.append((lambda o=o: o.steps, lambda t, o=o: setattr(o, "steps", t)))
        return out

    def set_active(self, members: Sequence[int]) -> None:
        """Compute only ``members`` from now on; the others' networks and optimizer state are set aside, unchanged.

        The training loop calls it whenever a run finishes, so a population's last members step at
        their own cost, not at the cost of all M. A set-aside member keeps its buffer, generators and
        counters, and :meth:`member_state_dict` still gives its whole state; made active again, it
        continues exactly where it stopped. The slots follow the members' order; with ``pad`` there
        are ``slot_count(M, len(members))`` of them, the padding taken from the members already in
        slots first (lowest index first), so the tensors move only when the slot count changes.
        """
        live = sorted({int(i) for i in members})
        if not live:  # an empty population computes nothing anyway: keep its tensors
            return
        if not all(0 <= i < self.members for i in live):
            raise ValueError(f"set_active: members must be in 0..{self.members - 1}, got {live}")
        size = slot_count(self.members, len(live)) if self.pad else len(live)
        spare = [i for i in self._held if i not in live] + [i for i in range(self.members)
                                                             if i not in live and i not in self._slot]
        new = sorted(live + spare[:size - len(live)])
        self._live = live
        if new == self._held:
            return
        for i in self._held:
            if i not in new:
                self._parked[i] = self._net_state(self._slot[i])
        back = [i for i in new if i not in self._slot]
        src = torch.as_tensor([self._slot.get(i, 0) for i in new], dtype=torch.long, device=self.device)
        for get, put in self._stacked():  # slot 0's tensors stand in for members coming back, then are overwritten
            put(get().index_select(0, src))
        self._held, self._slot = new, {i: s for s, i in enumerate(new)}
        self._all = torch.ones(len(new), dtype=torch.bool, device=self.device)
        for i in back:
            self._load_net(self._slot[i], self._parked.pop(i))

    @property
    def active(self) -> list[int]:
        """The members that act and learn (:meth:`set_active`; at first all)."""
        return list(self._live)

    @property
    def slots(self) -> list[int]:
        """The members whose networks the stacked tensors hold, slot by slot: the active ones and the padding."""
        return list(self._held)

    # -- one member in the one-learner layout

    def _net_state(self, s: int) -> dict[str, Any]:
        """Slot ``s``'s networks, optimizer states and temperature in :meth:`SAC.state_dict`'s layout (copies)."""
        sa = self.actor
        actor_params = list(sa.parameters())

        def opt(o: Adam, actor: bool) -> dict[str, Any]:
            pick = (lambda ts: sa.member_tensors(ts, s)) if actor else (lambda ts: [t[s].clone() for t in ts])
            return {"exp_avg": pick(o.exp_avg), "exp_avg_sq": pick(o.exp_avg_sq), "steps": o.steps[s].clone(),
                    "lr": o.lr, "betas": list(o.betas), "eps": o.eps}

        twin = lambda m: {k: v[s].detach().clone() for k, v in m.state_dict().items()}  # noqa: E731
        return {
            "actor": dict(zip(self._actor_keys, sa.member_tensors([p.detach() for p in actor_params], s), strict=True)),
            "qf": twin(self.qf), "qf_target": twin(self.qf_target),
            "actor_opt": opt(self.actor_opt, True), "q_opt": opt(self.q_opt, False),
            "alpha_opt": opt(self.alpha_opt, False) if self.alpha_opt is not None else {},
            "log_alpha": self.log_alpha.detach()[s].clone(),
        }

    def _load_net(self, s: int, d: dict[str, Any]) -> None:
        """Write the networks, optimizer states and temperature of a one-learner state ``d`` into slot ``s``."""
        sa = self.actor
        with torch.no_grad():
            sa.set_member_tensors(list(sa.parameters()), s, [d["actor"][k] for k in self._actor_keys])
            for mod, key in ((self.qf, "qf"), (self.qf_target, "qf_target")):
                for name, t in mod.state_dict().items():
                    t[s].copy_(d[key][name])
            for o, key, actor in ((self.actor_opt, "actor_opt", True), (self.q_opt, "q_opt", False),
                                  (self.alpha_opt, "alpha_opt", False)):
                if o is None:
                    continue
                for mine, theirs in ((o.exp_avg, d[key]["exp_avg"]), (o.exp_avg_sq, d[key]["exp_avg_sq"])):
                    if actor:
                        sa.set_member_tensors(mine, s, theirs)
                    else:
                        for t, src in zip(mine, theirs, strict=True):
                            t[s].copy_(src)
                o.steps[s] = d[key]["steps"]
            self.log_alpha[s] = d["log_alpha"]

    def member_state_dict(self, i: int) -> dict[str, Any]:
        """Member ``i``'s state exactly as :meth:`SAC.state_dict` lays it out (loadable into a ``SAC``)."""
        net = _clone_tree(self._parked[i]) if i in self._parked else self._net_state(self._slot[i])
        return {**net, "buffer": self.buffers[i].state_dict(), "generator": self.generators[i].get_state(),
                "np_rng": _np_rng_state(self.np_rngs[i]), "num_updates": self._member_updates[i]}

    def load_member_state_dict(self, i: int, d: dict[str, Any]) -> None:
        """Write a one-learner state (from :meth:`member_state_dict` or :meth:`SAC.state_dict`) into member ``i``."""
        if i in self._parked:
            self._parked[i] = _clone_tree({k: d[k] for k in self._parked[i]})
        else:
            self._load_net(self._slot[i], d)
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
