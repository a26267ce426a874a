"""Stage pretrain_diayn: |Z| DIAYN skills on the source env hc (Eq. 1-2).

Outputs: data/diayn/{policy.pt, discriminator.pt}; reports/diayn.json (flat metrics);
reports/plots/diayn.tsv (training log); reports/figures/skills.png and skills/skill_<z>.gif.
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
    agent, relabel, result = diayn.train_diayn(pre, seed=seed, device=params["device"], compile=params["compile"],
                                               checkpoint_path=ckpt)
    with pipeline.output_dir(OUT) as out:
        diayn.save_skills(out, agent, relabel, pre)
    write_tsv("reports/plots/diayn.tsv", result.episodes)

    make_env = lambda: diayn.make_source_env(pre["episode_steps"])  # noqa: E731
    ev = diayn.evaluate_skills(make_env, agent, relabel.disc, pre["n_skills"], pre["eval_episodes"], seed=seed + 1)
    ev_sampled = diayn.evaluate_skills(make_env, agent, relabel.disc, pre["n_skills"], pre["eval_episodes"],
                                       seed=seed + 1, deterministic=False)
    metrics = {"disc_accuracy": ev["accuracy"], "disc_accuracy_sampled": ev_sampled["accuracy"],
               "train_steps_per_s": result.steps_per_s, "final_return": result.final_return}
    for row in ev["per_skill"]:
        metrics[f"skill{row['skill']}_velocity"] = row["velocity"]
        metrics[f"skill{row['skill']}_accuracy"] = row["accuracy"]
    write_json("reports/diayn.json", metrics)
    report.plot_skills(ev["traces"], "reports/figures/skills.png")
    with pipeline.output_dir("reports/figures/skills") as gifs:
        if pre["gifs"]:
            diayn.render_skill_gifs(agent, pre, gifs)
    ckpt.unlink(missing_ok=True)
    print(f"pretrain_diayn: discriminator accuracy {ev['accuracy']:.3f} (sampled actions: {ev_sampled['accuracy']:.3f})")


if __name__ == "__main__":
    pipeline.run_stage(main)
