"""Stages pretrain_diayn and pretrain_diayn_walker2d: |Z| DIAYN skills on a body's source env hc (Eq. 1-2).

``python stages/pretrain_diayn.py [BODY]`` (default halfcheetah) trains with the body's params group
(``pretrain``, ``pretrain_walker2d``) into the body's own place (ist.bodies.Body.skills_dir and
diayn_reports), so that one body's skills never overwrite another's. What follows is the cheetah's.

Outputs: data/diayn/{policy.pt, discriminator.pt} (git-tracked: the pretrained skills travel with
the repository); reports/diayn.json (flat metrics: discriminator accuracy, every skill's velocity
and distance over a deterministic 250-step rollout); reports/plots/diayn.tsv (training log);
reports/diayn_length.tsv (the skills at every milestone). The tables stage draws their figures,
so that no plotting change retrains the skills. With ``pretrain.source: authors`` it imports the
authors' six published skills instead (data/authors; seconds): data/diayn/policy.pt only.
"""

import sys
from pathlib import Path

from ist import authors, diayn, pipeline
from ist.bodies import BODY_NAMES, DEFAULT_BODY, body_record, get_body
from ist.io import read_json, save_torch, write_json, write_tsv
from ist.params import ParamError, load

OUT = Path(get_body(DEFAULT_BODY).skills_dir)


def import_authors(pre: dict, seed: int) -> None:
    """``pretrain.source: authors``: the authors' six skills into data/diayn (no training), measured as ours are.

    No discriminator and no milestones (nothing was trained here): reports/plots/diayn.tsv and
    reports/diayn_length.tsv are written with their header only.
    """
    with pipeline.output_dir(OUT) as out:
        save_torch(out / "policy.pt", authors.policy_record())
    skills, n = diayn.load_skills(OUT, seed=seed + 1)
    make_env = lambda: diayn.make_source_env(diayn.EVAL_STEPS)  # noqa: E731
    ev = diayn.evaluate_skills(make_env, skills, None, n, pre["eval_episodes"], seed=seed + 1)
    ev_sampled = diayn.evaluate_skills(make_env, skills, None, n, pre["eval_episodes"], seed=seed + 1,
                                       deterministic=False)
    write_json("reports/diayn.json", diayn.skill_metrics(ev, ev_sampled))
    write_tsv("reports/plots/diayn.tsv", [], ["episode", "return", "disc_accuracy", "entropy"])
    write_tsv("reports/diayn_length.tsv", [], ["steps"])
    speeds = ", ".join(f"{r['velocity']:+.3f}" for r in ev_sampled["per_skill"])
    print(f"pretrain_diayn: imported the authors' {n} skills ({authors.DEFAULT_PRIMITIVE.name}); "
          f"forward velocity, sampled: {speeds} m/s")


def main(body_name: str = DEFAULT_BODY) -> None:
    if body_name not in BODY_NAMES:
        raise ParamError(f"stages/pretrain_diayn.py takes a body, one of {', '.join(BODY_NAMES)}; got {body_name!r}")
    body = get_body(body_name)
    params = load()
    pre, seed = params[body.pretrain_group], params["seed"]
    if pre["source"] == "authors":
        return import_authors(pre, seed)
    n, episodes = pre["n_skills"], pre["eval_episodes"]
    out_dir, reports = Path(body.skills_dir), body.diayn_reports
    # keyed by the cheetah's stage (the same script and modules: its deps give the code digest) and the body, not
    # by how far it trains: more steps (and milestones) resume the same run where it stopped
    ckpt = pipeline.checkpoint_path("pretrain_diayn", diayn.resume_key(pre), seed, *body_record(body.name).values())
    # Train to each milestone in turn (each resumes the last), measuring the skills there; the rows
    # measured so far outlive an interruption beside the checkpoint.
    measured = ckpt.with_name(ckpt.stem + "-milestones.json")
    rows = read_json(measured) if measured.exists() else []
    trained, seconds = 0.0, 0.0
    for steps in [m for m in pre["milestones"] if m < pre["steps"]] + [pre["steps"]]:
        if any(r["steps"] == steps for r in rows):
            continue
        agent, result = diayn.train_diayn(pre, seed=seed, device=params["device"], compile=params["compile"],
                                          checkpoint_path=ckpt, steps=steps, body=body.name)
        trained, seconds = trained + result.steps_per_s * result.seconds, seconds + result.seconds
        rows.append(diayn.milestone_row(agent, steps, n, episodes, seed=seed + 1, body=body.name))
        write_json(measured, rows)
        print(f"{body.pretrain_stage}: {steps} steps, accuracy {rows[-1]['disc_accuracy']:.3f}, "
              f"{rows[-1]['moving_skills']} of {n} skills move")
    with pipeline.output_dir(out_dir) as out:
        diayn.save_skills(out, agent, pre, body.name)
    write_tsv(reports["log"], result.episodes)
    write_tsv(reports["milestones"], rows)

    make_env = lambda: diayn.make_source_env(diayn.EVAL_STEPS, body.name)  # noqa: E731
    ev = diayn.evaluate_skills(make_env, agent, agent.disc, n, episodes, seed=seed + 1)
    ev_sampled = diayn.evaluate_skills(make_env, agent, agent.disc, n, episodes, seed=seed + 1, deterministic=False)
    metrics = {**diayn.skill_metrics(ev, ev_sampled), "train_steps_per_s": trained / max(seconds, 1e-9),
               "final_return": result.final_return}
    if body.terminate_unhealthy:  # a body that falls: how long each skill stands, and how many walk
        alive = diayn.alive_steps(lambda steps: diayn.make_source_env(steps, body.name), agent, n, seed=seed + 1)
        metrics.update(diayn.walking_metrics(ev, alive))
    write_json(reports["metrics"], metrics)
    ckpt.unlink(missing_ok=True)
    measured.unlink(missing_ok=True)
    print(f"{body.pretrain_stage}: discriminator accuracy {ev['accuracy']:.3f} (sampled actions: "
          f"{ev_sampled['accuracy']:.3f}); {metrics['moving_skills']} of {n} skills move at >= {diayn.MOVING} m/s")


if __name__ == "__main__":
    pipeline.run_stage(main, *sys.argv[1:2])
