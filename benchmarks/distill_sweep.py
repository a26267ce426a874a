"""Distillation sweep: held-out KL and nMSE of the independent skills against data, network and epochs.

The data are built with the library functions exactly as the stages build them
(stages/collect_states_actions.py, stages/pca_fastica.py, stages/distill_skills.py): the
committed pretrained skills in ``data/diayn/`` run ``L`` trajectories of ``T`` steps per
skill (``ist.collect.collect_states``), ``K`` actions per skill and state are sampled
(``ist.collect.collect_actions``), FastICA with ``ica.n_components`` components is fitted on
the flattened actions (``ist.ica.fit_ica``), the Gaussian targets come from
``ist.distill.targets`` and the network from ``ist.distill.train_distill`` with the
three-way split by whole trajectories (train / validation, which picks the epoch / test, which
is reported).

Collection is run once, at the largest ``L`` asked for (or read from the cache: the smallest
cached collection with at least that many trajectories); a smaller ``L`` takes the first ``L``
trajectories of every skill (trajectory ``i`` of skill ``z`` is reset with the seed of
``(seed, z, i)``, so these are the same starting states the pipeline would use at that ``L``;
the skills' action noise is drawn in batches of ``L`` envs, so the trajectories are equal in
distribution to, not bit-identical with, a collection at that ``L``). The ICA is refitted on
every subset, as the pipeline would. The collection is cached (``--cache``) so that a rerun
or a second sweep does not collect again; its wall time is measured once and reported per L
(scaled by L / L_max: collection is linear in the number of states).

Every (L, architecture, epochs) configuration is one row of the TSV (``--out``, appended row
by row as each finishes, so nothing is lost when the sweep is stopped): train / val / test KL
at the chosen (best validation) epoch, that epoch, test nMSE of the mean action
(``ist.distill.normalised_mse``), the test KL with the targets' std floored at 2 % of each
skill's scale (evaluation only: how much of the KL near-deterministic targets make), the
noise floor, distillation wall and CPU seconds (CPU seconds are the cost when other processes
share the cores) and the collection and ICA wall seconds of its L, and the L of the collection it was taken from. Rows already in ``--out`` (same key) are skipped.

    OMP_NUM_THREADS=1 python benchmarks/distill_sweep.py --json          # the default grid
    OMP_NUM_THREADS=1 python benchmarks/distill_sweep.py --L 20 40 --hidden 256,256 512,512,512 --epochs 100
    OMP_NUM_THREADS=1 python benchmarks/distill_sweep.py --configs "40:256x256:100" "40:512x512x512:60:b1024"

A configuration string is ``L:WxWxW:EPOCHS[:bBATCH][:lrLR][:head][:floorF]``; ``head`` switches on
one output head per independent skill, ``floorF`` a standard-deviation floor of F times each
skill's output scale. Threads: ``--threads`` (default 1) for torch; set ``OMP_NUM_THREADS`` to
the same before starting.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

EVAL_FLOOR = 0.02  # test_kl_floor002: the test KL with the targets' std floored at 2 % of each skill's scale
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ist import collect, diayn, distill, ica  # noqa: E402

FIELDS = ["L", "hidden_sizes", "epochs", "batch_size", "lr", "per_skill_head", "sigma_floor", "n_states",
          "train_kl", "val_kl", "test_kl", "best_epoch", "test_nmse", "val_nmse", "train_nmse", "test_kl_unfloored", "test_kl_floor002", "last_val_kl",
          "noise_floor", "distill_s", "distill_cpu_s", "collect_s", "ica_s", "collected_L", "threads"]


def collect_data(L: int, T: int, K: int, seed: int, cache: Path | None) -> dict:
    """States, skill and trajectory ids, actions (|Z|, K, N, n) at L trajectories a skill, and the wall time."""
    path = None if cache is None else cache / f"collect_L{L}_T{T}_K{K}_seed{seed}.npz"
    if cache is not None:  # the smallest cached collection with at least L trajectories a skill
        cached = sorted((int(p.name.split("_")[1][1:]), p) for p in cache.glob(f"collect_L*_T{T}_K{K}_seed{seed}.npz"))
        for L_cached, p in cached:
            if L_cached >= L:
                with np.load(p) as d:
                    return {k: d[k] for k in d.files}
    t0 = time.perf_counter()
    agent, n_skills = diayn.load_skills(ROOT / "data" / "diayn", seed=seed, device="cpu")
    policy = diayn.skill_policy(agent, n_skills)
    states, skill_ids = collect.collect_states(lambda: diayn.make_source_env(T), policy, n_skills, L, T, seed=seed,
                                               sampling="skills")
    t1 = time.perf_counter()
    actions = collect.collect_actions(states, policy, n_skills, K)
    t2 = time.perf_counter()
    out = {"states": states, "skill_ids": skill_ids, "actions": actions,
           "traj_ids": collect.trajectory_ids(len(states), T), "states_s": np.float64(t1 - t0),
           "actions_s": np.float64(t2 - t1), "L": np.int64(L)}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, **out)
        os.replace(tmp, path)
    return out


def subset(data: dict, L: int, T: int) -> dict:
    """The first L trajectories of every skill of a collection at L_max (ordered skill, trajectory, time)."""
    L_max = int(data["L"])
    n_skills = data["actions"].shape[0]
    if L > L_max:
        raise ValueError(f"L={L} exceeds the collected L={L_max}")
    rows = np.concatenate([np.arange(z * L_max * T, z * L_max * T + L * T) for z in range(n_skills)])
    states = data["states"][rows]
    scale = L / L_max
    return {"states": states, "actions": data["actions"][:, :, rows], "traj_ids": collect.trajectory_ids(len(states), T),
            "collect_s": scale * float(data["states_s"] + data["actions_s"]), "collected_L": L_max}


def independent_targets(actions: np.ndarray, n_components: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """As stages/pca_fastica.py and stages/distill_skills.py: FastICA, then (mu, sigma) and A^'s range; ICA seconds."""
    t0 = time.perf_counter()
    _, K, N, n = actions.shape
    A = collect.flatten_all(actions).astype(float)
    res = ica.fit_ica(A, n_components, fun="logcosh", seed=seed, max_iter=1000, tol=1e-6)
    del A
    A_hat = collect.unflatten_all(res.S_hat, K, N, n).astype("float32")
    del res
    ica_s = time.perf_counter() - t0
    mu, sigma = distill.targets(A_hat)
    low, high = distill.action_range(A_hat)
    return mu, sigma, np.stack([low, high]), ica_s


def parse_config(text: str, defaults: dict) -> dict:
    """``L:WxW:EPOCHS[:bBATCH][:lrLR][:head][:floorF]`` -> a configuration dict."""
    parts = text.split(":")
    if len(parts) < 3:
        raise argparse.ArgumentTypeError(f"a configuration is L:WxW:EPOCHS[:bB][:lrX][:head][:floorF], got {text!r}")
    cfg = dict(defaults, L=int(parts[0]), hidden_sizes=[int(w) for w in parts[1].split("x")], epochs=int(parts[2]))
    for p in parts[3:]:
        if p.startswith("b"):
            cfg["batch_size"] = int(p[1:])
        elif p.startswith("lr"):
            cfg["lr"] = float(p[2:])
        elif p == "head":
            cfg["per_skill_head"] = True
        elif p.startswith("floor"):
            cfg["sigma_floor"] = float(p[5:])
        else:
            raise argparse.ArgumentTypeError(f"unknown configuration part {p!r} in {text!r}")
    return cfg


def key(row: dict) -> tuple:
    return (int(row["L"]), "x".join(map(str, row["hidden_sizes"])) if isinstance(row["hidden_sizes"], list)
            else str(row["hidden_sizes"]), int(row["epochs"]), int(row["batch_size"]), float(row["lr"]),
            str(row["per_skill_head"]) in ("True", "true", "1"), float(row["sigma_floor"]))


def done_keys(path: Path) -> set:
    if not path.exists():
        return set()
    with open(path) as f:
        return {key(r) for r in csv.DictReader(f, delimiter="\t")}


def append_row(path: Path, row: dict) -> None:
    """Append one row (and fsync); a file written with other columns is first rewritten with these."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        with open(path) as f:
            reader = csv.DictReader(f, delimiter="\t")
            if reader.fieldnames != FIELDS:
                old = list(reader)
                with open(path.with_suffix(".tmp"), "w") as g:
                    w = csv.DictWriter(g, fieldnames=FIELDS, delimiter="\t", lineterminator="\n", extrasaction="ignore")
                    w.writeheader()
                    w.writerows(old)
                os.replace(path.with_suffix(".tmp"), path)
    new = not path.exists()
    with open(path, "a") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS, delimiter="\t", lineterminator="\n", extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerow({**row, "hidden_sizes": "x".join(map(str, row["hidden_sizes"]))})
        f.flush()
        os.fsync(f.fileno())


def run_one(cfg: dict, targets: dict, seed: int, log_dir: Path | None) -> dict:
    """Train one configuration on one L's targets; the row of the sweep table."""
    d = targets[cfg["L"]]
    t0, c0 = time.perf_counter(), time.process_time()
    net, log, metrics = distill.train_distill(
        d["states"], d["mu"], d["sigma"], hidden_sizes=cfg["hidden_sizes"], epochs=cfg["epochs"],
        batch_size=cfg["batch_size"], lr=cfg["lr"], val_fraction=cfg["val_fraction"],
        test_fraction=cfg["test_fraction"], groups=d["traj_ids"], action_range=(d["range"][0], d["range"][1]),
        per_skill_head=cfg["per_skill_head"], sigma_floor=cfg["sigma_floor"], seed=seed)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    # how much of the test KL comes from near-deterministic targets: the same network against the test
    # targets with their std floored at EVAL_FLOOR x each skill's scale (evaluation only)
    test = distill.split_trajectories(d["traj_ids"], cfg["val_fraction"], cfg["test_fraction"],
                                      torch.Generator().manual_seed(seed))["test"]
    obs = torch.from_numpy(d["states"])[test]
    mu_n = (torch.from_numpy(d["mu"]).permute(1, 0, 2)[test] - net.out_mean) / net.out_scale
    sigma_n = (torch.from_numpy(d["sigma"]).permute(1, 0, 2)[test] / net.out_scale).clamp_min(EVAL_FLOOR)
    floored = distill.evaluate_split(net, obs, mu_n, sigma_n)[0]
    if log_dir is not None:
        log_dir.mkdir(parents=True, exist_ok=True)
        name = "_".join(map(str, key(cfg))).replace(" ", "")
        with open(log_dir / f"{name}.json", "w") as f:
            json.dump(log, f)
    return {**cfg, "n_states": int(d["states"].shape[0]), **{k: metrics[k] for k in (
        "train_kl", "val_kl", "test_kl", "best_epoch", "test_nmse", "val_nmse", "train_nmse")},
        "test_kl_unfloored": metrics.get("test_kl_unfloored", metrics["test_kl"]),
        "test_kl_floor002": floored, "last_val_kl": log[-1]["val_kl"], "noise_floor": d["floor"], "distill_s": wall, "distill_cpu_s": cpu,
        "collect_s": d["collect_s"], "ica_s": d["ica_s"], "collected_L": d["collected_L"], "threads": torch.get_num_threads()}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--L", type=int, nargs="+", default=[5, 10, 20, 40], help="trajectories per skill")
    ap.add_argument("--hidden", nargs="+", default=["256,256"], help="layer widths, e.g. 256,256 512,512,512")
    ap.add_argument("--epochs", type=int, nargs="+", default=[100])
    ap.add_argument("--configs", nargs="*", default=None, help="explicit configurations (see the module doc)")
    ap.add_argument("--batch-size", type=int, default=256)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--per-skill-head", action="store_true")
    ap.add_argument("--sigma-floor", type=float, default=0.0)
    ap.add_argument("--val-fraction", type=float, default=0.1)
    ap.add_argument("--test-fraction", type=float, default=0.1)
    ap.add_argument("--T", type=int, default=250)
    ap.add_argument("--K", type=int, default=100)
    ap.add_argument("--n-components", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--cache", type=Path, default=Path("/tmp/ist_distill_sweep"), help="collection cache ('' : none)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "distill_sweep.tsv", help="TSV, appended row by row")
    ap.add_argument("--log-dir", type=Path, default=None, help="write each configuration's per-epoch log here")
    ap.add_argument("--collect-only", action="store_true", help="only build (and cache) the collection")
    ap.add_argument("--json", action="store_true", help="print every row as one JSON object a line")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    cache = args.cache if str(args.cache) else None

    defaults = {"batch_size": args.batch_size, "lr": args.lr, "per_skill_head": args.per_skill_head,
                "sigma_floor": args.sigma_floor, "val_fraction": args.val_fraction, "test_fraction": args.test_fraction}
    if args.configs:
        configs = [parse_config(c, defaults) for c in args.configs]
    else:
        configs = [dict(defaults, L=L, hidden_sizes=[int(w) for w in h.split(",")], epochs=e)
                   for L in args.L for h in args.hidden for e in args.epochs]
    L_max = max(c["L"] for c in configs)
    data = collect_data(L_max, args.T, args.K, args.seed, cache)
    print(f"collection at L={L_max}: states {float(data['states_s']):.1f} s, actions {float(data['actions_s']):.1f} s",
          file=sys.stderr, flush=True)
    if args.collect_only:
        return
    done = done_keys(args.out)
    targets: dict[int, dict] = {}
    for cfg in configs:
        if key(cfg) in done:
            print(f"skip {key(cfg)} (in {args.out})", file=sys.stderr, flush=True)
            continue
        if cfg["L"] not in targets:
            targets.clear()  # one L's targets at a time: A^ at L=40 is large
            sub = subset(data, cfg["L"], args.T)
            mu, sigma, rng, ica_s = independent_targets(sub["actions"], args.n_components, args.seed)
            targets[cfg["L"]] = {"states": sub["states"], "traj_ids": sub["traj_ids"], "mu": mu, "sigma": sigma,
                                 "range": rng, "collect_s": sub["collect_s"], "ica_s": ica_s,
                                 "collected_L": sub["collected_L"],
                                 "floor": distill.kl_noise_floor(args.K, mu.shape[2])}
            del sub
            rel = sigma / np.sqrt(mu.var(axis=1, keepdims=True) + (sigma**2).mean(axis=1, keepdims=True))
            print(f"L={cfg['L']}: ICA {ica_s:.1f} s; target std / skill scale: quantiles 0.1%, 1%, 10%, 50% = "
                  f"{np.quantile(rel, [0.001, 0.01, 0.1, 0.5]).round(4).tolist()}", file=sys.stderr, flush=True)
        row = run_one(cfg, targets, args.seed, args.log_dir)
        append_row(args.out, row)
        done.add(key(cfg))
        if args.json:
            print(json.dumps({k: row[k] for k in FIELDS}), flush=True)
        else:
            print(" ".join(f"{k}={row[k]:.4g}" if isinstance(row[k], float) else f"{k}={row[k]}" for k in FIELDS),
                  flush=True)


if __name__ == "__main__":
    main()
