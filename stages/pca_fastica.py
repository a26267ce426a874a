"""Stage pca_fastica: the PCA spectrum of the primitive actions (Fig. 1), |Z^|, and FastICA (Eq. 5-7).

Output: data/ica/ica.npz (W_P, W_I, W, mean, mixing, eigenvalues, independent actions
A_hat of shape (|Z^|, K, |S~|, n)); reports/ica.json; reports/figures/pca_spectrum.png.
"""

import numpy as np

from ist import collect, ica, pipeline, report
from ist.bodies import body_of, body_record, check_body, recorded_body
from ist.io import load_npz, save_npz, write_json
from ist.params import ParamError, load


def main() -> None:
    params = load()
    p, seed, body = params["ica"], params["seed"], body_of(params)
    data = load_npz(pipeline.require("data/collect/data.npz", "collect_states_actions"))
    check_body(recorded_body(data), body.name, "data/collect/data.npz")
    actions = data["actions"]
    n_skills, K, N, n = actions.shape
    A = collect.flatten_all(actions).astype(float)
    spectra = ica.action_spectra(actions)
    spectrum, means = spectra["samples"], spectra["means"]
    # The K samples of two skills at one state are drawn independently: their noise adds only to the
    # diagonal of the skills' covariance and flattens the spectrum. The spectrum of the per-state means
    # shows how the skills' behaviours correlate, so `auto` counts components on it; FastICA is fit on
    # the K-sample actions, as Eq. 5 has it (distillation needs the K samples of every independent action).
    try:
        k = ica.choose_n_components(means["shares"], p["n_components"], p["variance"])
    except ValueError as e:
        raise ParamError(str(e)) from None
    res = ica.fit_ica(A, k, fun=p["fun"], seed=seed, max_iter=p["max_iter"], tol=p["tol"])
    A_hat = collect.unflatten_all(res.S_hat, K, N, n).astype("float32")
    with pipeline.output_dir("data/ica") as out:
        save_npz(out / "ica.npz", W_P=res.W_P, W_I=res.W_I, W=res.W, mean=res.mean, mixing=res.mixing,
                 eigenvalues=spectrum["eigenvalues"], A_hat=A_hat,
                 **{k: np.array(v) for k, v in body_record(body.name).items()})
    metrics = {"n_components": k, "variance_kept": ica.variance_kept(spectrum["shares"], k),
               "variance_kept_means": ica.variance_kept(means["shares"], k),
               "reconstruction_error": ica.reconstruction_error(A, res), "n_iter": res.n_iter}
    for i, (ev, share, mean_share) in enumerate(zip(spectrum["eigenvalues"], spectrum["shares"], means["shares"], strict=True), 1):
        metrics[f"eigenvalue_{i}"] = float(ev)
        metrics[f"share_{i}"] = float(share)
        metrics[f"mean_share_{i}"] = float(mean_share)
    write_json("reports/ica.json", metrics)
    report.plot_pca_spectrum(spectrum["shares"], "reports/figures/pca_spectrum.png", n_components=k,
                             mean_shares=means["shares"])
    shares = ", ".join(f"{100 * s:.2f}%" for s in spectrum["shares"])
    mean_shares = ", ".join(f"{100 * s:.2f}%" for s in means["shares"])
    print(f"pca_fastica: shares {shares} (per-state means: {mean_shares}); |Z^| = {k}, keeps "
          f"{100 * metrics['variance_kept']:.2f}% ({100 * metrics['variance_kept_means']:.2f}% of the means)")


if __name__ == "__main__":
    pipeline.run_stage(main)
