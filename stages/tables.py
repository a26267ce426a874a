"""Stage tables: Table 1 (reports/table.md, table.csv), reports/metrics.json, Fig. 7 and Fig. 8; the skills' figures.

Reads data/transfer/<method>/ of every method in transfer.methods; draws
reports/figures/transfer/transfer_<family>.png (returns per episode), one GIF and frame strip of
the final IST policy per level, the per-level TSV plots for `dvc plots`, and
reports/figures/envs.png (one frame of each target env at each Table 1 level).
"""

from pathlib import Path

import numpy as np

from ist import diayn, pipeline, report, transfer
from ist.bodies import body_of, pretrain_of
from ist.io import read_tsv, write_json, write_text, write_tsv
from ist.params import FAMILIES, families, level_name, load, target_levels
from ist.study.load import load_runs
from ist.study.plan import Level
from ist.study.tables import BOOTSTRAP_SENTENCE, run_metrics, study_table, table_markdown


def main() -> None:
    params = load()
    tp = params["transfer"]
    methods = tp["methods"]
    levels = [(fam, geom, level_name(fam, geom)) for fam, geom in target_levels(params)]
    for m in methods:
        pipeline.require(f"data/transfer/{m}/summary.json", f"transfer@{m}")
    wanted = {lvl for _, _, lvl in levels}
    # the same reading, bootstrap and table as the studies' (ist.study), over this run's data/transfer
    runs = [r for r in load_runs("data/transfer", alpha=tp["alpha"]) if r.method in methods and r.level in wanted]
    table = study_table(runs)
    caps = ", ".join(f"{m.upper()} {tp['max_steps'][m]}" for m in methods)
    md = table_markdown(table, [Level(fam, lvl, geom) for fam, geom, lvl in levels], alpha=table["alpha"].iloc[0]
                        if len(table) else "auto", methods=methods)
    write_text("reports/table.md",
               f"Success rate (%) within {tp['episodes']} training episodes (seeds: {tp['seeds']}; episode cap in "
               f"steps: {caps}), in brackets its 95 % interval. {BOOTSTRAP_SENTENCE}\n\n" + md)
    write_text("reports/table.csv", table.to_csv(index=False))
    write_json("reports/metrics.json", run_metrics(runs, table))

    labels = {lvl: report.level_label(geom) for _, geom, lvl in levels}
    with pipeline.output_dir("reports/figures/transfer") as fig, pipeline.output_dir("reports/plots/transfer") as plots:
        draw(params, runs, levels, labels, fig, plots)
    from ist.render import env_gallery

    env_gallery({fam: params["envs"][fam]["levels"] for fam in FAMILIES}, "reports/figures/envs.png",
                body=body_of(params).name)
    draw_skills(pretrain_of(params), body_of(params).name)
    print(md)


def draw_skills(pre: dict, body_name: str) -> None:
    """The body's DIAYN skills: torso x and height of each (deterministic), velocity against pretraining steps, GIFs."""
    from ist.bodies import get_body
    from ist.render import render_skill_gifs

    body = get_body(body_name)
    agent, n = diayn.load_skills(pipeline.require(body.skills_dir, body.pretrain_stage), device="cpu", body=body.name)
    traces = []
    for z in range(n):
        env = diayn.SkillEnv(diayn.make_source_env(diayn.EVAL_STEPS, body.name), n, skill=z)
        r = diayn.rollout(env, lambda o: agent.act(o, deterministic=True), seed=1000 * z)
        traces.append({"skill": z, "x": r["x"], "z": r["z"]})
        env.close()
    report.plot_skills(traces, "reports/figures/skills.png")
    report.plot_skill_length(read_tsv(body.diayn_reports["milestones"]), n, "reports/figures/diayn_length.png")
    with pipeline.output_dir("reports/figures/skills") as gifs:
        if pre["gifs"]:
            render_skill_gifs(agent, pre, gifs, body=body.name)


def draw(params: dict, runs: list, levels: list[tuple], labels: dict, fig: Path, plots: Path) -> None:
    """Fig. 7 (returns per episode), the per-level TSVs for `dvc plots`, Fig. 8 (IST GIFs)."""
    tp = params["transfer"]
    methods = tp["methods"]
    returns = {m: {} for m in methods}
    for r in sorted(runs, key=lambda r: r.seed):
        returns[r.method].setdefault(r.level, []).append(r.returns)
    for fam in families(params):
        fam_levels = [lvl for f, _, lvl in levels if f == fam]
        report.plot_transfer({m: {labels[lvl]: v for lvl, v in per.items()} for m, per in returns.items()},
                             [labels[lvl] for lvl in fam_levels], fig / f"transfer_{fam}.png",
                             title=f"{report.FAMILY_LABELS[fam]}: return per training episode")
    for _, _, lvl in levels:
        n = min(len(v) for per in returns.values() for v in per[lvl])
        rows = [{"episode": i + 1, **{m: float(np.mean([v[i] for v in returns[m][lvl]])) for m in methods}}
                for i in range(n)]
        write_tsv(plots / f"{lvl}.tsv", rows, ["episode", *methods])

    if tp["gifs"] and "ist" in methods:
        from ist.render import render_frames, save_gif, save_strip

        inputs = transfer.source_state_bound(pipeline.require("data/collect/data.npz", "collect_states_actions"),
                                             tp["input_clip"])
        for fam, geom, lvl in levels:
            agent, meta = transfer.load_policy(f"data/transfer/ist/{lvl}/seed{tp['seeds'][0]}/policy.pt",
                                               body=body_of(params).name)
            # the policy as trained and evaluated: deterministic, its skills sampled (seeded by the episode)
            env = transfer.make_method_env("ist", fam, geom, tp["max_steps"]["ist"], inputs=inputs,
                                           skills_dir="data/skills", skill_obs=tp["skill_obs"],
                                           body=body_of(params).name, render_mode="rgb_array", width=320, height=240)
            frames = render_frames(env, policy=lambda o, a=agent: a.act(o, deterministic=True),
                                   steps=tp["max_steps"]["ist"], every=4)
            save_gif(frames, fig / f"ist_{lvl}.gif", fps=5)
            save_strip(frames, fig / f"ist_{lvl}.png", n=6)


if __name__ == "__main__":
    pipeline.run_stage(main)
