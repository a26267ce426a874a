"""Stage collect_states_actions: key states S~ (Eq. 3) and primitive actions A_z (Eq. 4).

Output: data/collect/data.npz with states (|S~|, 17), skill_ids (|S~|,), traj_ids (|S~|,) and
actions (|Z|, K, |S~|, n) (and ``body`` on another body than the cheetah); reports/collect.json. The skills and
the source env are those of the body that ``body`` names.
"""

import numpy as np

from ist import collect, diayn, pipeline
from ist.bodies import body_of, body_record
from ist.io import save_npz, write_json
from ist.params import load


def main() -> None:
    params = load()
    c, seed, body = params["collect"], params["seed"], body_of(params)
    agent, n_skills = diayn.load_skills(pipeline.require(body.skills_dir, body.pretrain_stage), seed=seed,
                                        device=params["device"], body=body.name)
    policy = diayn.skill_policy(agent, n_skills)
    states, skill_ids = collect.collect_states(lambda: diayn.make_source_env(c["T"], body.name), policy, n_skills,
                                               c["L"], c["T"], seed=seed, sampling=c["sampling"])
    actions = collect.collect_actions(states, policy, n_skills, c["K"])
    with pipeline.output_dir("data/collect") as out:
        save_npz(out / "data.npz", states=states, skill_ids=skill_ids, actions=actions,
                 traj_ids=collect.trajectory_ids(len(states), c["T"]),
                 **{k: np.array(v) for k, v in body_record(body.name).items()})
    write_json("reports/collect.json", {"n_states": int(states.shape[0]), "n_skills": n_skills,
                                        "action_std": float(actions.std())})
    print(f"collect_states_actions: {states.shape[0]} states, actions {tuple(actions.shape)}")


if __name__ == "__main__":
    pipeline.run_stage(main)
