"""Write the study's inputs (study/inputs, in git) from the work tree's build of the skills.

Once, from one build: every skill unit then trains on these on any CPU (ist.study.inputs), so
rewriting them changes the skills under every skill level already committed, which would have to
rerun. It refuses to overwrite them unless --force.

    python stages/study_inputs.py [--force]   reads data/skills/skills.pt and data/collect/data.npz
"""

import argparse
import sys

import torch

from ist import pipeline
from ist.params import ParamError
from ist.study import inputs, record


def main(force: bool = False) -> None:
    if (inputs.DIR / inputs.RECORD).exists() and not force:
        raise ParamError(f"{inputs.DIR} exists and every skill level trained on it: --force to rewrite it")
    pipeline.require("data/skills/skills.pt", "distill_skills")
    pipeline.require("data/collect/data.npz", "collect_states_actions")
    rec = inputs.write(made_by={"cpu": record.cpu_model(), "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
                                "commit": record.git("rev-parse", "HEAD") or "unknown"})
    print(f"wrote {inputs.DIR}: {rec['md5']} from data/skills {rec['source']['data/skills']}, "
          f"data/collect {rec['source']['data/collect']}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--force", action="store_true", help="rewrite study/inputs (every skill level would rerun)")
    pipeline.run_stage(main, ap.parse_args(sys.argv[1:]).force)
