"""Stage pretrain_diayn: |Z| DIAYN skills on the source env hc (Eq. 1-2).

Outputs: data/diayn/{policy.pt, discriminator.pt} (git-tracked: the pretrained skills travel with
the repository); reports/diayn.json (flat metrics: discriminator accuracy, every skill's velocity
and distance over a deterministic 250-step rollout); reports/plots/diayn.tsv (training log);
reports/figures/skills.png and skills/skill_<z>.gif.
"""

from pathlib import Path

from ist import diayn, pipeline, report
from ist.io import write_json, write_tsv
from ist.params import load

OUT = Path("data/diayn")


def main() -> None:
    params = load()
    pre, seed = params["pretrain"], params["seed"]
    ckpt = pipeline.checkpoint_path("pretrain_diayn", pre, seed)
    agent, result = diayn.train_diayn(pre, seed=seed, device=params["device"], compile=params["compile"],
                                      checkpoint_path=ckpt)
    with pipeline.output_dir(OUT) as out:
        diayn.save_skills(out, agent, pre)
    write_tsv("reports/plots/diayn.tsv", result.episodes)

    make_env = lambda: diayn.make_source_env(diayn.EVAL_STEPS)  # noqa: E731
    n, episodes = pre["n_skills"], pre["eval_episodes"]
    ev = diayn.evaluate_skills(make_env, agent, agent.disc, n, episodes, seed=seed + 1)
    ev_sampled = diayn.evaluate_skills(make_env, agent, agent.disc, n, episodes, seed=seed + 1, deterministic=False)
    metrics = {**diayn.skill_metrics(ev, ev_sampled), "train_steps_per_s": result.steps_per_s,
               "final_return": result.final_return}
    write_json("reports/diayn.json", metrics)
    report.plot_skills(ev["traces"], "reports/figures/skills.png")
    with pipeline.output_dir("reports/figures/skills") as gifs:
        if pre["gifs"]:
            diayn.render_skill_gifs(agent, pre, gifs)
    ckpt.unlink(missing_ok=True)
    print(f"pretrain_diayn: discriminator accuracy {ev['accuracy']:.3f} (sampled actions: {ev_sampled['accuracy']:.3f}); "
          f"{metrics['moving_skills']} of {n} skills move at >= {diayn.MOVING} m/s")


if __name__ == "__main__":
    pipeline.run_stage(main)
