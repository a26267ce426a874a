"""Stage distill_skills: the independent-skill network pi^_theta(a^|s, z^) by Gaussian KL (Eq. 8-9).

Output: data/skills/skills.pt; reports/plots/distill.tsv (per epoch: train/val/test KL and the
val/test nMSE of the mean action, Fig. 6); reports/distill.json; reports/figures/distill_loss.png.
"""

from ist import distill, pipeline, report
from ist.bodies import body_of, check_body, recorded_body
from ist.io import load_npz, write_json, write_tsv
from ist.params import load


def main() -> None:
    params = load()
    p, body = params["distill"], body_of(params)
    data = load_npz(pipeline.require("data/collect/data.npz", "collect_states_actions"))
    ica_out = load_npz(pipeline.require("data/ica/ica.npz", "pca_fastica"))
    for what, record in (("data/collect/data.npz", data), ("data/ica/ica.npz", ica_out)):
        check_body(recorded_body(record), body.name, what)
    A_hat = ica_out["A_hat"]
    mu, sigma = distill.targets(A_hat)
    # Train / validation (picks the epoch) / test (reported), by whole trajectories; the skills'
    # actions stay in the range Â was seen in.
    net, log, metrics = distill.train_distill(
        data["states"], mu, sigma, hidden_sizes=p["hidden_sizes"], epochs=p["epochs"], batch_size=p["batch_size"],
        lr=p["lr"], val_fraction=p["val_fraction"], test_fraction=p["test_fraction"], groups=data["traj_ids"],
        per_skill_head=p["per_skill_head"], sigma_floor=p["sigma_floor"], action_range=distill.action_range(A_hat),
        seed=params["seed"], progress="distill_skills")
    with pipeline.output_dir("data/skills") as out:
        distill.save_skill_net(out / "skills.pt", net, body.name)
    write_tsv("reports/plots/distill.tsv", log)
    first = log[0]
    K, n = A_hat.shape[1], A_hat.shape[3]
    floor = distill.kl_noise_floor(K, n)  # the lowest held-out KL that K-sample targets allow
    write_json("reports/distill.json", {
        **metrics, "val_kl_init": first["val_kl"], "val_kl_drop": first["val_kl"] / max(metrics["val_kl"], 1e-30),
        "test_kl_init": first["test_kl"], "val_kl_noise_floor": floor, "n_skills": net.config["n_skills"]})
    report.plot_distill_loss(log, "reports/figures/distill_loss.png", floor=floor, best_epoch=metrics["best_epoch"])
    print(f"distill_skills: test KL {first['test_kl']:.3g} -> {metrics['test_kl']:.3g}, test nMSE "
          f"{metrics['test_nmse']:.3g} (epoch {metrics['best_epoch']}, picked on validation: KL {metrics['val_kl']:.3g}; "
          f"floor of {K}-sample targets {floor:.3g})")


if __name__ == "__main__":
    pipeline.run_stage(main)
