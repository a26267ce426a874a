"""Stage distill_skills: the independent-skill network pi^_theta(a^|s, z^) by Gaussian KL (Eq. 8-9).

Output: data/skills/skills.pt; reports/plots/distill.tsv (train/val KL per epoch, Fig. 6);
reports/distill.json; reports/figures/distill_loss.png.
"""

from ist import distill, pipeline, report
from ist.io import load_npz, write_json, write_tsv
from ist.params import load


def main() -> None:
    params = load()
    p = params["distill"]
    data = load_npz(pipeline.require("data/collect/data.npz", "collect_states_actions"))
    A_hat = load_npz(pipeline.require("data/ica/ica.npz", "pca_fastica"))["A_hat"]
    mu, sigma = distill.targets(A_hat)
    # Validation holds out whole trajectories; the skills' actions stay in the range Â was seen in.
    net, log = distill.train_distill(data["states"], mu, sigma, hidden_sizes=p["hidden_sizes"], epochs=p["epochs"],
                                     batch_size=p["batch_size"], lr=p["lr"], val_fraction=p["val_fraction"],
                                     groups=data["traj_ids"], input_clip=p["input_clip"],
                                     action_range=distill.action_range(A_hat), seed=params["seed"],
                                     progress="distill_skills")
    with pipeline.output_dir("data/skills") as out:
        distill.save_skill_net(out / "skills.pt", net)
    write_tsv("reports/plots/distill.tsv", log)
    first, best = log[0], min(log, key=lambda r: r["val_kl"])  # the returned net is the best-validation epoch
    K, n = A_hat.shape[1], A_hat.shape[3]
    floor = distill.kl_noise_floor(K, n)  # the lowest held-out KL that K-sample targets allow
    write_json("reports/distill.json", {
        "val_kl": best["val_kl"], "train_kl": best["train_kl"], "best_epoch": best["epoch"], "val_kl_init": first["val_kl"],
        "val_kl_drop": first["val_kl"] / max(best["val_kl"], 1e-30),
        "val_kl_noise_floor": floor, "n_skills": net.config["n_skills"]})
    report.plot_distill_loss(log, "reports/figures/distill_loss.png", floor=floor)
    print(f"distill_skills: validation KL {first['val_kl']:.3g} -> {best['val_kl']:.3g} (epoch {best['epoch']}; "
          f"floor of {K}-sample targets {floor:.3g})")


if __name__ == "__main__":
    pipeline.run_stage(main)
