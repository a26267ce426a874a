"""A population's tail: the time of a population step with all of 9 members live against 1 of 9 live.

One population of ``--members`` SAC runs (the transfer stage's SAC: ``transfer`` params of
params.yaml, 2x256, batch 256) trains with the project's loop (``ist.sac.train_population``) on
the hurdle HCH d=2.2 h=0.3 with raw actions (the env and update costs of every transfer method,
without the skill network). Every run is one episode and the runs finish one by one: member
``k >= 1`` after ``--steps + (k - 1) * PHASE`` steps, member 0 ``--steps`` steps after the last of
them. So the same run first steps all members live (each past its warm-up), then ``members - 1``,
..., 2 for ``PHASE`` steps each, then one: its time per population step (act, env steps, replay
inserts, one update) is measured in every phase, in the same process.

``ratio`` = (time of a step with 1 live) / (time of a step with all live), each the median over
the steps after ``WARMUP`` steps of its phase (past the warm-up and the compilations); the ideal is
about 1/members plus the env step. Before the population set finished members aside
(``PopulationSAC.set_active``) it was about 1: the update computed all of them.
``compiles`` = the graphs ``torch.compile`` made of the update in the run (dynamo's
``unique_graphs``; it makes one per slot count: ``ist.sac.population.slot_count``), ``compile_s``
the seconds of the population steps in which they were made, ``step_ms`` the median step of every
live count with those steps left out (with padding, a count computes as many slots as its bucket).

    python benchmarks/population_tail.py --json                 # 9 members, 1 thread, fp32
    python benchmarks/population_tail.py --json --members 3 --threads 2 --no-compile
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from ist import envs, transfer
from ist.params import load
from ist.sac import PopulationSAC, train_population
from torch._dynamo.utils import counters

WARMUP = 40  # steps of the first and last phases left out (the first updates at a new population size compile)
PHASE = 30  # steps of each phase between them (members - 1 down to 2 live)


def _graphs() -> int:
    return int(counters["stats"]["unique_graphs"])


def step_times(members: int, steps: int, threads: int, compile: bool, family: str, geometry: dict,
               dtype: str = "float32") -> tuple[dict[int, list[float]], dict[int, list[bool]]]:
    """Seconds of every population step keyed by how many members were live in it, and whether it compiled."""
    torch.set_num_threads(threads)
    tp = {**load()["transfer"], "dtype": dtype}
    last = steps + (members - 2) * PHASE  # when the last member but member 0 finishes
    cap = [last + steps] + [steps + (k - 1) * PHASE for k in range(1, members)]
    envs_ = [envs.make(family, max_steps=c, **geometry) for c in cap]
    agent = PopulationSAC(envs_[0].observation_space.shape[0], envs_[0].action_space.shape[0],
                          transfer.sac_config(tp, "cpu", compile), seeds=list(range(members)))
    marks: list[tuple[float, int, int]] = []
    train_population(envs_, agent, cap[0], stop=lambda eps: len(eps) >= 1,
                     before_step=lambda live: marks.append((time.perf_counter(), len(live), _graphs())))
    marks.append((time.perf_counter(), 0, _graphs()))
    out: dict[int, list[float]] = {}
    compiled: dict[int, list[bool]] = {}
    for (t0, n, g0), (t1, _, g1) in zip(marks[:-1], marks[1:], strict=True):
        out.setdefault(n, []).append(t1 - t0)
        compiled.setdefault(n, []).append(g1 > g0)
    return out, compiled


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=9)
    ap.add_argument("--steps", type=int, default=600, help="steps of the phase with all live (incl. the warm-up)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-compile", action="store_true", help="eager updates (compile=False)")
    ap.add_argument("--json", action="store_true", help="one JSON object")
    a = ap.parse_args()
    p = load()
    start = p["transfer"]["learning_starts"] + 1 + WARMUP
    if a.steps <= start + 20:
        ap.error(f"--steps must exceed learning_starts + 1 + {WARMUP} + 20 = {start + 20}")
    graphs = _graphs()
    times, compiled = step_times(a.members, a.steps, a.threads, not a.no_compile, "hch", {"d": 2.2, "h": 0.3})
    # the all-live phase: past the warm-up and the first updates; the one-live phase: past its first WARMUP steps
    all_live = times[a.members][start:]
    one_live = times[1][WARMUP:]
    plain = {n: [t for t, c in zip(ts, compiled[n], strict=True) if not c] for n, ts in times.items()}
    plain[a.members] = all_live  # its steps before `start` are warm-up steps without an update
    t_all, t_one = float(np.median(all_live)), float(np.median(one_live))
    row = {"members": a.members, "threads": a.threads, "compile": not a.no_compile, "dtype": "float32",
           "all_live_step_ms": round(1e3 * t_all, 3), "one_live_step_ms": round(1e3 * t_one, 3),
           "ratio": round(t_one / t_all, 4), "ideal": round(1 / a.members, 4),
           "steps_measured": [len(all_live), len(one_live)], "compiles": _graphs() - graphs,
           "compile_s": round(sum(t for n, ts in times.items() for t, c in zip(ts, compiled[n], strict=True) if c), 1),
           "step_ms": {n: round(1e3 * float(np.median(plain[n])), 3) for n in sorted(times, reverse=True)}}
    if a.json:
        print(json.dumps(row))
    else:
        print(f"{a.members} live: {row['all_live_step_ms']} ms a step; 1 of {a.members} live: "
              f"{row['one_live_step_ms']} ms; ratio {row['ratio']} (ideal {row['ideal']})")


if __name__ == "__main__":
    main()
