"""Speed of one SAC gradient step: the project's ``ist.sac.SAC.update`` against a CleanRL-style baseline.

Sizes: obs 17, act 6 (HalfCheetah), 2x256 ReLU networks, batch 256, fp32, autotuned alpha.
The baseline is a plain eager PyTorch update as in CleanRL's ``sac_continuous_action.py``:
two separate Q networks, separate Adam optimizers for critics / actor / alpha, ``zero_grad``
+ ``backward`` + ``step``, and a Python loop over parameters for the Polyak target update.
Both sample their batches from preallocated tensors with a seeded ``torch.Generator``.

Populations (``ist.sac.PopulationSAC``): ``--members 8`` also measures one compiled update
that advances 8 independent learners (stacked weights, batched products), ``--dtypes float32
bfloat16`` each precision (bf16 = autocast of the products; weights, optimizer and losses stay
fp32). A population's ``updates_per_s`` counts population updates; ``ratio`` is member-updates
per second (``members * updates_per_s``) over the baseline's.

All contenders are measured in the same process, in alternating rounds (so a neighbour's load
hits all alike), after warm-up; the median round is reported. The first (compiling) call of
each compiled update is timed separately as ``compile_seconds``. ``torch.set_num_threads`` is
set to ``--threads`` (default: all cores, 2 here).

    python benchmarks/sac_update.py --json          # one JSON object (DESIGN.md contract)
    python benchmarks/sac_update.py --json --eager  # also the project's update without compile (a list)
    python benchmarks/sac_update.py --json --members 8 --dtypes float32 bfloat16   # populations (a list)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

from ist.sac import SAC, PopulationSAC, SACConfig

OBS_DIM, ACT_DIM, HIDDEN, BATCH = 17, 6, 256, 256


# ----------------------------------------------------------------------------- CleanRL-style baseline


class SoftQNetwork(nn.Module):
    def __init__(self, obs_dim: int = OBS_DIM, act_dim: int = ACT_DIM):
        super().__init__()
        self.fc1 = nn.Linear(obs_dim + act_dim, HIDDEN)
        self.fc2 = nn.Linear(HIDDEN, HIDDEN)
        self.fc3 = nn.Linear(HIDDEN, 1)

    def forward(self, x, a):
        x = torch.cat([x, a], 1)
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        return self.fc3(x)


class BaselineActor(nn.Module):
    def __init__(self, obs_dim: int = OBS_DIM, act_dim: int = ACT_DIM):
        super().__init__()
        self.fc1 = nn.Linear(obs_dim, HIDDEN)
        self.fc2 = nn.Linear(HIDDEN, HIDDEN)
        self.fc_mean = nn.Linear(HIDDEN, act_dim)
        self.fc_logstd = nn.Linear(HIDDEN, act_dim)

    def forward(self, x):
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        mean = self.fc_mean(x)
        log_std = torch.tanh(self.fc_logstd(x))
        return mean, -5 + 0.5 * (2 - (-5)) * (log_std + 1)

    def get_action(self, x):
        mean, log_std = self(x)
        normal = torch.distributions.Normal(mean, log_std.exp())
        x_t = normal.rsample()
        y_t = torch.tanh(x_t)
        log_prob = normal.log_prob(x_t) - torch.log(1 - y_t.pow(2) + 1e-6)
        return y_t, log_prob.sum(1, keepdim=True)


class BaselineSAC:
    """CleanRL's update, verbatim in structure (every step updates the actor, like the project)."""

    def __init__(self, data: dict[str, torch.Tensor], seed: int = 0):
        torch.manual_seed(seed)
        dims = data["obs"].shape[1], data["act"].shape[1]
        self.actor = BaselineActor(*dims)
        self.qf1, self.qf2 = SoftQNetwork(*dims), SoftQNetwork(*dims)
        self.qf1_target, self.qf2_target = SoftQNetwork(*dims), SoftQNetwork(*dims)
        self.qf1_target.load_state_dict(self.qf1.state_dict())
        self.qf2_target.load_state_dict(self.qf2.state_dict())
        self.q_optimizer = torch.optim.Adam(list(self.qf1.parameters()) + list(self.qf2.parameters()), lr=1e-3)
        self.actor_optimizer = torch.optim.Adam(list(self.actor.parameters()), lr=3e-4)
        self.target_entropy = -float(dims[1])
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.alpha = self.log_alpha.exp().item()
        self.a_optimizer = torch.optim.Adam([self.log_alpha], lr=3e-4)
        self.data, self.gen, self.gamma, self.tau = data, torch.Generator().manual_seed(seed), 0.99, 0.005

    def sample(self, size: int | None = None) -> tuple[torch.Tensor, ...]:
        """A batch from the first ``size`` rows of the data (default: all)."""
        idx = torch.randint(0, self.data["obs"].shape[0] if size is None else size, (BATCH,), generator=self.gen)
        return tuple(self.data[k][idx] for k in ("obs", "act", "rew", "next_obs", "terminated"))

    def update(self, batch: tuple[torch.Tensor, ...] | None = None):
        obs, act, rew, nobs, done = self.sample() if batch is None else batch
        with torch.no_grad():
            next_actions, next_log_pi = self.actor.get_action(nobs)
            qf1_next = self.qf1_target(nobs, next_actions)
            qf2_next = self.qf2_target(nobs, next_actions)
            min_qf_next = torch.min(qf1_next, qf2_next) - self.alpha * next_log_pi
            next_q = rew.flatten() + (1 - done.flatten()) * self.gamma * min_qf_next.view(-1)
        qf1_a = self.qf1(obs, act).view(-1)
        qf2_a = self.qf2(obs, act).view(-1)
        qf_loss = F.mse_loss(qf1_a, next_q) + F.mse_loss(qf2_a, next_q)
        self.q_optimizer.zero_grad()
        qf_loss.backward()
        self.q_optimizer.step()

        pi, log_pi = self.actor.get_action(obs)
        min_qf_pi = torch.min(self.qf1(obs, pi), self.qf2(obs, pi))
        actor_loss = ((self.alpha * log_pi) - min_qf_pi).mean()
        self.actor_optimizer.zero_grad()
        actor_loss.backward()
        self.actor_optimizer.step()

        with torch.no_grad():
            _, log_pi = self.actor.get_action(obs)
        alpha_loss = (-self.log_alpha.exp() * (log_pi + self.target_entropy)).mean()
        self.a_optimizer.zero_grad()
        alpha_loss.backward()
        self.a_optimizer.step()
        self.alpha = self.log_alpha.exp().item()

        for param, target_param in zip(self.qf1.parameters(), self.qf1_target.parameters(), strict=True):
            target_param.data.copy_(self.tau * param.data + (1 - self.tau) * target_param.data)
        for param, target_param in zip(self.qf2.parameters(), self.qf2_target.parameters(), strict=True):
            target_param.data.copy_(self.tau * param.data + (1 - self.tau) * target_param.data)


# ----------------------------------------------------------------------------- measurement


def random_data(n: int, seed: int = 0, obs_dim: int = OBS_DIM) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {"obs": torch.randn(n, obs_dim, generator=g), "act": torch.rand(n, ACT_DIM, generator=g) * 2 - 1,
            "rew": torch.randn(n, generator=g), "next_obs": torch.randn(n, obs_dim, generator=g),
            "terminated": (torch.rand(n, generator=g) < 0.01).float()}


def make_project_sac(data: dict[str, torch.Tensor], compile: bool) -> SAC:
    agent = SAC(OBS_DIM, ACT_DIM, SACConfig(hidden_sizes=(HIDDEN, HIDDEN), batch_size=BATCH, compile=compile,
                                            device="cpu"), seed=0)
    n = data["obs"].shape[0]
    for k in ("obs", "act", "rew", "next_obs", "terminated"):
        getattr(agent.buffer, k)[:n] = data[k]
    agent.buffer.size = agent.buffer.ptr = n
    return agent


def make_population(data: dict[str, torch.Tensor], members: int, dtype: str) -> PopulationSAC:
    """A compiled population whose every member samples from the same random data."""
    agent = PopulationSAC(OBS_DIM, ACT_DIM, SACConfig(hidden_sizes=(HIDDEN, HIDDEN), batch_size=BATCH, dtype=dtype,
                                                      device="cpu"), seeds=range(members))
    n = data["obs"].shape[0]
    for buf in agent.buffers:
        for k in ("obs", "act", "rew", "next_obs", "terminated"):
            getattr(buf, k)[:n] = data[k]
        buf.size = buf.ptr = n
    return agent


def timed(fn, n: int) -> float:
    """Updates per second of ``n`` calls of ``fn``."""
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - t)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print JSON only")
    p.add_argument("--rounds", type=int, default=7, help="alternating measurement rounds")
    p.add_argument("--updates", type=int, default=100, help="single-learner updates per round and contender")
    p.add_argument("--threads", type=int, default=os.cpu_count(), help="torch.set_num_threads")
    p.add_argument("--eager", action="store_true", help="also measure the project's update with compile=False")
    p.add_argument("--members", type=int, nargs="*", default=[], help="population sizes to measure, e.g. 4 8")
    p.add_argument("--dtypes", nargs="+", default=["float32"], choices=["float32", "bfloat16"],
                   help="precisions of the population variants")
    args = p.parse_args()
    torch.set_num_threads(args.threads)

    data = random_data(10_000)
    baseline = BaselineSAC(data)
    contenders: dict[str, tuple] = {"baseline": (baseline.update, 1, "float32", 0.0)}  # fn, members, dtype, compile s
    t = time.perf_counter()
    project = make_project_sac(data, compile=True)
    project.update()
    contenders["compiled"] = (project.update, 1, "float32", time.perf_counter() - t)
    if args.eager:
        eager = make_project_sac(data, compile=False)
        contenders["eager (compile=False)"] = (eager.update, 1, "float32", 0.0)
    for m in args.members:
        for dtype in args.dtypes:
            t = time.perf_counter()
            pop = make_population(data, m, dtype)
            pop.update()
            contenders[f"population M={m} {dtype}"] = (pop.update, m, dtype, time.perf_counter() - t)
    for fn, *_ in contenders.values():  # warm-up
        timed(fn, 10)

    rates: dict[str, list[float]] = {k: [] for k in contenders}
    for _ in range(args.rounds):
        for name, (fn, members, _, _) in contenders.items():
            # about the same wall time per contender and round: fewer calls of bigger updates
            rates[name].append(timed(fn, max(5, args.updates // members)))
    med = {k: statistics.median(v) for k, v in rates.items()}

    out = []
    for name, (_, members, dtype, compile_seconds) in contenders.items():
        if name == "baseline":
            continue
        out.append({"variant": name, "baseline_updates_per_s": med["baseline"], "updates_per_s": med[name],
                    "members": members, "dtype": dtype, "member_updates_per_s": members * med[name],
                    "ratio": members * med[name] / med["baseline"], "compile_seconds": compile_seconds,
                    "threads": args.threads, "rounds": args.rounds})
    if args.json:
        print(json.dumps(out[0] if len(out) == 1 else out))
    else:
        for o in out:
            print(f"{o['variant']:>28}: {o['member_updates_per_s']:7.1f} member-updates/s, baseline "
                  f"{o['baseline_updates_per_s']:7.1f}, ratio {o['ratio']:.2f}, compile {o['compile_seconds']:.1f} s")
        print(f"per-round rates: {json.dumps({k: [round(x, 1) for x in v] for k, v in rates.items()})}")


if __name__ == "__main__":
    main()
