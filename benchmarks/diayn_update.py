"""Speed of one DIAYN training step: the project's compiled step against an eager CleanRL-style one.

One DIAYN step = a discriminator step on the batch, the DIAYN rewards of Eq. 2 from its logits, and
a SAC update on the relabelled batch. Sizes are the pipeline's defaults: 6 skills (observation
17 + 6), action 6, 2x256 policy, critics and discriminator, batch 256, fixed alpha 0.1.

- baseline: the eager CleanRL-style SAC update of benchmarks/sac_update.py plus an eager
  discriminator step (``nn.Sequential``, ``torch.optim.Adam``, ``zero_grad``/``backward``/``step``)
  on the same batch, as a plain PyTorch DIAYN would do it;
- the project's step, ``ist.diayn.DIAYNAgent.update``: all of it one ``torch.compile`` graph
  (``--dtypes float32 bfloat16``; bf16 = autocast of the SAC products, output layers and the
  discriminator in fp32).

Measured in the same process, in alternating rounds after warm-up; the median round is reported.

    python benchmarks/diayn_update.py --json                           # fp32 (one JSON object)
    python benchmarks/diayn_update.py --json --dtypes float32 bfloat16  # both (a JSON list)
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
from sac_update import ACT_DIM, BATCH, HIDDEN, BaselineSAC, random_data, timed

from ist.diayn import DIAYNAgent, Discriminator, diayn_reward
from ist.sac import SACConfig

N_SKILLS, SOURCE = 6, 17


def skill_data(n: int) -> dict[str, torch.Tensor]:
    """Random transitions whose observations end in a one-hot skill."""
    data = random_data(n, obs_dim=SOURCE + N_SKILLS)
    z = torch.randint(0, N_SKILLS, (n,), generator=torch.Generator().manual_seed(1))
    onehot = F.one_hot(z, N_SKILLS).float()
    data["obs"][:, SOURCE:] = onehot
    data["next_obs"][:, SOURCE:] = onehot
    return data


class BaselineDIAYN(BaselineSAC):
    """CleanRL's SAC update preceded by an eager discriminator step that relabels the batch."""

    def __init__(self, data: dict[str, torch.Tensor]):
        super().__init__(data)
        self.alpha = 0.1  # DIAYN's fixed entropy scale (the baseline still runs CleanRL's alpha step)
        self.disc = nn.Sequential(nn.Linear(SOURCE, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, HIDDEN), nn.ReLU(),
                                  nn.Linear(HIDDEN, N_SKILLS))
        self.disc_opt = torch.optim.Adam(self.disc.parameters(), lr=3e-4)

    def update(self):
        obs, act, _, nobs, done = self.sample()
        z = obs[:, SOURCE:].argmax(-1)
        logits = self.disc(nobs[:, :SOURCE])
        loss = F.cross_entropy(logits, z)
        self.disc_opt.zero_grad()
        loss.backward()
        self.disc_opt.step()
        super().update((obs, act, diayn_reward(logits.detach(), z), nobs, done))


def make_agent(data: dict[str, torch.Tensor], dtype: str, compile: bool = True) -> DIAYNAgent:
    cfg = SACConfig(hidden_sizes=(HIDDEN, HIDDEN), batch_size=BATCH, alpha=0.1, policy_lr=3e-4, q_lr=3e-4,
                    compile=compile, dtype=dtype, device="cpu")
    agent = DIAYNAgent(SOURCE + N_SKILLS, ACT_DIM, cfg, seed=0, disc=Discriminator(N_SKILLS, [HIDDEN, HIDDEN]))
    n = data["obs"].shape[0]
    for k in ("obs", "act", "rew", "next_obs", "terminated"):
        getattr(agent.buffer, k)[:n] = data[k]
    agent.buffer.size = agent.buffer.ptr = n
    return agent


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print JSON only")
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--steps", type=int, default=100, help="steps per round and contender")
    p.add_argument("--threads", type=int, default=os.cpu_count())
    p.add_argument("--dtypes", nargs="+", default=["float32"], choices=["float32", "bfloat16"])
    p.add_argument("--eager", action="store_true", help="also the project's step with compile=False")
    args = p.parse_args()
    torch.set_num_threads(args.threads)

    data = skill_data(10_000)
    contenders: dict[str, tuple] = {"baseline": (BaselineDIAYN(data).update, "float32", 0.0)}
    variants = [(d, True) for d in args.dtypes] + ([("float32", False)] if args.eager else [])
    for dtype, compile in variants:
        t = time.perf_counter()
        agent = make_agent(data, dtype, compile)
        agent.update()
        name = f"{'compiled' if compile else 'eager'} {dtype}"
        contenders[name] = (agent.update, dtype, time.perf_counter() - t)
    for fn, *_ in contenders.values():
        timed(fn, 10)
    rates: dict[str, list[float]] = {k: [] for k in contenders}
    for _ in range(args.rounds):
        for name, (fn, *_) in contenders.items():
            rates[name].append(timed(fn, args.steps))
    med = {k: statistics.median(v) for k, v in rates.items()}
    out = [{"variant": name, "baseline_steps_per_s": med["baseline"], "steps_per_s": med[name], "dtype": dtype,
            "ratio": med[name] / med["baseline"], "compile_seconds": compile_s, "threads": args.threads,
            "rounds": args.rounds}
           for name, (_, dtype, compile_s) in contenders.items() if name != "baseline"]
    if args.json:
        print(json.dumps(out[0] if len(out) == 1 else out))
    else:
        for o in out:
            print(f"{o['variant']:>18}: {o['steps_per_s']:6.1f} steps/s, baseline {o['baseline_steps_per_s']:6.1f}, "
                  f"ratio {o['ratio']:.2f}, compile {o['compile_seconds']:.1f} s")


if __name__ == "__main__":
    main()
