"""Stage untrained_rollouts of study/dvc.yaml: every method's untrained policy and random actions, on every level.

Every method's untrained policy (its run's networks at each seed, before any update, played as the
training loop plays episode 0: the warm-up's uniform actions, then samples of the policy) and uniform
random actions, on every Table 1 level (ist/study/untrained.py says how): ist_published, bias, pst, pss
on the authors' skills (study/authors: its params and inputs), ist on ours (study), sac. It reads no
run, so a committed run never replays it; the stage untrained sets the paper's cells against it.

Output: reports/study/untrained_seeds.csv (policy, family, level, seed, episodes, successes).

    python stages/study_untrained_rollouts.py [--episodes 100]
"""

import argparse
import sys
import time

import torch

from ist import pipeline
from ist.study import inputs
from ist.study import untrained as ut
from ist.study.studies import FIRST, get


def main(episodes: int = 100) -> None:
    start = time.perf_counter()
    torch.set_num_threads(1)  # batches of 100 small rows: one thread is fastest, and leaves the other core free
    studies = {name: get(name) for name in ("first", "authors")}
    for name, st in studies.items():
        inputs.require(st.inputs, what=f"untrained_rollouts ({name}): ")
    rows = ut.untrained({name: (st.load_params(), st.inputs) for name, st in studies.items()}, episodes=episodes)
    ut.write_seeds(rows, FIRST.reports / "untrained_seeds.csv")
    print(f"untrained_rollouts: {len(rows)} batches, {sum(r['episodes'] for r in rows)} episodes in "
          f"{time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100, help="episodes a policy, level and seed (default 100)")
    a = ap.parse_args(sys.argv[1:])
    pipeline.run_stage(lambda: main(a.episodes))
