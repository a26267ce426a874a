"""How far outside the key states S~ do the skills' inputs land on the target envs? ``world`` against ``terrain``.

A short transfer run of each skill method (IST, PST, PSS: one population of the nine Table 1
levels, ``--episodes`` training episodes a run; with ``--no-updates`` the whole run is SAC's warm-up,
uniform-random weights of the skills, no update, a fraction of the time) once with the skills seeing the torso height in
world terms (``transfer.skill_obs: world``, the authors' and this project's before the issue
"Fair targets") and once measured from the ground beneath the torso (``terrain``, the default).
Both use the one input rule of every skill method (``transfer.input_clip``). Reported per
method and level: the largest input z-score a run met (before clipping, in standard deviations
of S~) and the largest skill action (before bounding). Needs the pipeline's ``data/collect``,
``data/skills`` and ``data/diayn``: run it in a checkout where ``dvc repro`` has run.

A short run's largest z-score is often a velocity's, whatever the terrain. So a second probe
(``--probe``) isolates the height: the fastest forward DIAYN skill alone (the PSS env with its
score fixed on that skill, the skill's actions sampled) runs onto each level for ``--episodes``
episodes; reported per level are the largest |z-score| of the height entry (the skills' first
input) and of any input, for ``world`` and ``terrain``, and how far the runner got.

    python benchmarks/skill_inputs.py --json --out reports/skill_inputs.json
    python benchmarks/skill_inputs.py --episodes 3 --methods pst
    python benchmarks/skill_inputs.py --probe --episodes 3 --out reports/skill_inputs_probe.json
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch

from ist import envs, transfer
from ist.io import write_json
from ist.params import FAMILIES, level_name, load


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--methods", nargs="+", default=["ist", "pst", "pss"], choices=["ist", "pst", "pss"])
    p.add_argument("--episodes", type=int, default=3, help="training episodes a run")
    p.add_argument("--modes", nargs="+", default=["world", "terrain"], choices=["world", "terrain"])
    p.add_argument("--no-updates", action="store_true", help="no SAC update: uniform-random transfer actions (SAC's warm-up) probe the envs")
    p.add_argument("--threads", type=int, default=os.cpu_count())
    p.add_argument("--probe", action="store_true", help="the forward-runner probe of the height entry instead")
    p.add_argument("--json", action="store_true")
    p.add_argument("--out", default=None, help="also write the rows to this JSON file")
    args = p.parse_args()
    torch.set_num_threads(args.threads)

    params = load()
    plan = [(fam, g, params["seed"]) for fam in FAMILIES for g in params["envs"][fam]["levels"]]
    inputs = transfer.source_state_bound("data/collect/data.npz", params["transfer"]["input_clip"])
    if args.probe:
        return report(probe(plan, inputs, params, args), args)
    rows = []
    for method in args.methods:
        for mode in args.modes:
            tp = {**params["transfer"], "episodes": args.episodes, "eval_episodes": 0, "skill_obs": mode}
            if args.no_updates:  # SAC updates once its step count passes learning_starts: never, here
                tp["learning_starts"] = args.episodes * tp["max_steps"][method] + 1
            t = time.perf_counter()
            runs = transfer.run_population(method, plan, tp, inputs=inputs, skills_dir="data/skills",
                                           diayn_dir="data/diayn", device="cpu", compile=params["compile"])
            seconds = time.perf_counter() - t
            for (fam, g, _), r in zip(plan, runs, strict=True):
                rows.append({"method": method, "skill_obs": mode, "level": level_name(fam, g),
                             "max_abs_zscore": r["max_abs_zscore"], "max_abs_skill_action": r["max_abs_skill_action"],
                             "success_rate": r["success_rate"], "seconds": seconds})
            print(f"{method} {mode}: {seconds:.0f} s", flush=True)
    out = {"episodes": args.episodes, "updates": not args.no_updates, "input_clip": params["transfer"]["input_clip"],
           "rows": rows}
    report(out, args)


def probe(plan: list, inputs: transfer.InputBound, params: dict, args: argparse.Namespace) -> dict:
    """The fastest forward primitive skill runs onto every level; z-scores of what the skills see, both ways."""
    with open("reports/diayn.json") as f:
        velocity = {z: v for z, v in ((int(k[5:-9]), v) for k, v in json.load(f).items()
                                      if k.startswith("skill") and k.endswith("_velocity"))}
    runner = max(velocity, key=velocity.get)
    skills = transfer.load_skills("pss", inputs=inputs, diayn_dir="data/diayn")
    scores = -np.ones(skills.k)
    scores[runner] = 1.0
    cap = params["transfer"]["max_steps"]["ist"]
    rows = []
    for fam, g, seed in plan:
        for mode in args.modes:
            env = transfer.make_method_env("pss", fam, g, cap, skills=skills, skill_obs=mode)
            z_height, z_any, x_max = 0.0, 0.0, -np.inf
            for ep in range(args.episodes):
                obs, _ = env.reset(seed=seed + ep)
                done = False
                while not done:
                    z = np.abs((envs.skill_observation(obs, mode) - inputs.mean) / inputs.std)
                    z_height, z_any = max(z_height, float(z[0])), max(z_any, float(z.max()))
                    obs, _, terminated, truncated, _ = env.step(scores)
                    x_max = max(x_max, float(obs[envs.SOURCE_OBS_DIM]))
                    done = terminated or truncated
            env.close()
            rows.append({"level": level_name(fam, g), "skill_obs": mode, "max_abs_zscore_height": z_height,
                         "max_abs_zscore": z_any, "x_reached": x_max})
    return {"probe": f"skill {runner} ({velocity[runner]:+.2f} m/s) alone", "episodes": args.episodes,
            "height_std": float(inputs.std[0]), "rows": rows}


def report(out: dict, args: argparse.Namespace) -> None:
    rows = out["rows"]
    if args.out:
        write_json(args.out, out)
    if args.json:
        print(json.dumps(out))
    elif "probe" in out:
        for r in rows:
            print(f"{r['skill_obs']:8s} {r['level']:16s} height z {r['max_abs_zscore_height']:6.1f}  "
                  f"any z {r['max_abs_zscore']:6.1f}  x reached {r['x_reached']:5.1f}")
    else:
        for r in rows:
            print(f"{r['method']} {r['skill_obs']:8s} {r['level']:16s} z {r['max_abs_zscore']:6.1f}  "
                  f"a {r['max_abs_skill_action']:6.2f}")


if __name__ == "__main__":
    main()
