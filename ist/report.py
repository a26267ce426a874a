"""Figures of the default pipeline: Fig. 1 (PCA spectrum), Fig. 6 (distillation loss), Fig. 7 (transfer returns)
and the skills figures of DIAYN; the labels of families and levels. Pure functions over plain data (tables: ist.study.tables)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ist.io import atomic_path  # noqa: E402
from ist.methods import REGISTRY  # noqa: E402

METHOD_LABELS = {name: m.label for name, m in REGISTRY.items()}  # ist.methods: one record a method
FAMILY_LABELS = {"hch": "HCH", "hca": "HCA", "hcu": "HCU"}


def _save(fig, path: str | Path) -> Path:
    try:
        return atomic_path(path, lambda tmp: fig.savefig(tmp, dpi=110, bbox_inches="tight"), suffix=Path(path).suffix)
    finally:
        plt.close(fig)


def plot_skills(traces: Sequence[dict], path: str | Path, dt: float = 0.05) -> Path:
    """Torso x and height over one episode of each skill (how differently the skills move)."""
    fig, (ax_x, ax_z) = plt.subplots(1, 2, figsize=(11, 3.8))
    for tr in traces:
        t = np.arange(len(tr["x"])) * dt
        ax_x.plot(t, np.asarray(tr["x"]) - tr["x"][0], label=f"skill {tr['skill']}")
        ax_z.plot(t, tr["z"], label=f"skill {tr['skill']}")
    ax_x.set(xlabel="time (s)", ylabel="torso x − x₀ (m)", title="Forward progress per skill")
    ax_z.set(xlabel="time (s)", ylabel="torso height (m)", title="Torso height per skill")
    ax_x.legend(fontsize=8, ncol=2)
    return _save(fig, path)


def plot_skill_length(rows: Sequence[dict], n_skills: int, path: str | Path, moving: float = 1.0) -> Path:
    """Each skill's mean forward velocity (and the discriminator's accuracy) against pretraining steps.

    No rows (skills imported with ``pretrain.source: authors``, not trained): a figure that says so.
    """
    steps = np.array([r["steps"] for r in rows], dtype=float)
    fig, ax = plt.subplots(figsize=(7, 4))
    if not rows:
        ax.text(0.5, 0.5, "no pretraining here: the skills were imported\n(pretrain.source: authors)",
                ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return _save(fig, path)
    for z in range(n_skills):
        ax.plot(steps, [float(r[f"skill{z}_velocity"]) for r in rows], "o-", label=f"skill {z}")
    for v in (-moving, moving):
        ax.axhline(v, color="gray", ls=":", lw=1)
    ax.set(xlabel="DIAYN env steps", ylabel="mean forward velocity (m/s), 250-step rollout",
           title="Skills against pretraining length")
    acc = ax.twinx()
    acc.plot(steps, [float(r["disc_accuracy"]) for r in rows], "k--", label="discriminator accuracy")
    acc.set(ylabel="discriminator accuracy", ylim=(0, 1.05))
    lines, labels = ax.get_legend_handles_labels()
    l2, lab2 = acc.get_legend_handles_labels()
    ax.legend(lines + l2, labels + lab2, fontsize=7, ncol=2, loc="best")
    return _save(fig, path)


def plot_pca_spectrum(shares: Sequence[float], path: str | Path, n_components: int | None = None,
                      mean_shares: Sequence[float] | None = None) -> Path:
    """Fig. 1: each principal component's share of the primitive actions' variance.

    ``shares`` is the spectrum of the K-sample actions (Eq. 4); ``mean_shares``, if given, that of
    the per-state means over the K samples (no sampling noise), drawn beside it.
    """
    series = [("K-sample actions", np.asarray(shares), "tab:blue")]
    if mean_shares is not None:
        series.append(("per-state means", np.asarray(mean_shares), "tab:green"))
    k = np.arange(1, len(shares) + 1)
    width = 0.8 / len(series)
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for i, (label, sh, color) in enumerate(series):
        x = k + (i - (len(series) - 1) / 2) * width
        bars = ax.bar(x, 100 * sh, width=width, color=color, label=f"share, {label}")
        ax.plot(k, 100 * np.cumsum(sh), "o-", color=color, alpha=0.6, label=f"cumulative, {label}")
        for b, v in zip(bars, sh, strict=True):
            ax.annotate(f"{100 * v:.1f}", (b.get_x() + b.get_width() / 2, b.get_height()), ha="center", va="bottom",
                        fontsize=7)
    if n_components:
        ax.axvline(n_components + 0.5, color="gray", ls="--", lw=1, label=f"|Ẑ| = {n_components}")
    ax.set(xlabel="principal component", ylabel="% of variance", title=f"PCA of {len(shares)} primitive skills' actions",
           xticks=k)
    ax.legend(fontsize=7)
    return _save(fig, path)


def plot_distill_loss(log: Sequence[dict], path: str | Path, floor: float | None = None,
                      best_epoch: int | None = None) -> Path:
    """Fig. 6: the independent-skill network's KL per epoch (log scale) and, beside it, the nMSE of its mean action.

    ``log``: ``ist.distill.train_distill``'s rows (``train_kl``, ``val_kl``; ``test_kl``, ``val_nmse``,
    ``test_nmse`` when present). ``floor``: the lowest expected held-out KL of K-sample targets
    (ist.distill.kl_noise_floor). ``best_epoch``: the epoch picked on validation (a dotted line).
    """
    df = pd.DataFrame(log)
    has_nmse = "test_nmse" in df
    fig, axes = plt.subplots(1, 2 if has_nmse else 1, figsize=(10 if has_nmse else 6, 3.8), squeeze=False)
    ax = axes[0, 0]
    ax.semilogy(df["epoch"], df["train_kl"], color="black", label="train")
    ax.semilogy(df["epoch"], df["val_kl"], color="tab:blue", alpha=0.6, label="validation (picks the epoch)")
    if "test_kl" in df:
        ax.semilogy(df["epoch"], df["test_kl"], color="tab:orange", label="test (reported)")
    if floor is not None:
        ax.axhline(floor, color="tab:red", ls="--", lw=1, label="noise floor of the K-sample targets")
    if best_epoch is not None:
        ax.axvline(best_epoch, color="gray", ls=":", lw=1, label=f"chosen epoch {best_epoch}")
    ax.set(xlabel="epoch", ylabel="KL(π̂θ ‖ N(μ, σ)), nats", title="Distillation loss")
    ax.legend(fontsize=7)
    if has_nmse:
        ax = axes[0, 1]
        ax.semilogy(df["epoch"], df["val_nmse"], color="tab:blue", alpha=0.6, label="validation")
        ax.semilogy(df["epoch"], df["test_nmse"], color="tab:orange", label="test")
        if best_epoch is not None:
            ax.axvline(best_epoch, color="gray", ls=":", lw=1)
        ax.set(xlabel="epoch", ylabel="MSE(mean, μ) / Var(μ)", title="Normalised error of the mean action (held out)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average (the first points average what exists so far)."""
    y = np.asarray(y, dtype=float)
    if window <= 1 or len(y) == 0:
        return y
    c = np.cumsum(np.insert(y, 0, 0.0))
    idx = np.arange(1, len(y) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def plot_transfer(curves: dict[str, dict[str, list[np.ndarray]]], levels: Sequence[str], path: str | Path,
                  title: str, window: int = 10) -> Path:
    """Fig. 7: smoothed return per episode of each method on each level; band = min..max over seeds."""
    fig, axes = plt.subplots(1, len(levels), figsize=(5 * len(levels), 3.6), squeeze=False)
    for ax, level in zip(axes[0], levels, strict=True):
        for method, per_level in curves.items():
            runs = [smooth(r, window) for r in per_level.get(level, []) if len(r)]
            if not runs:
                continue
            n = min(len(r) for r in runs)
            stack = np.stack([r[:n] for r in runs])
            x = np.arange(1, n + 1)
            line, = ax.plot(x, stack.mean(0), label=METHOD_LABELS.get(method, method))
            if len(runs) > 1:
                ax.fill_between(x, stack.min(0), stack.max(0), color=line.get_color(), alpha=0.2)
        ax.set(xlabel="episode", ylabel="return", title=level)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    return _save(fig, path)


def level_label(geometry: dict) -> str:
    """Column label of a level, as in the paper's Table 1: ``d=2.2 h=0.3``, ``u=8°``; ``u=8° slab`` for HCA's
    slab layout (a layout other than the default is named after the numbers)."""
    numbers = " ".join(f"{k}={v:g}°" if k == "u" else f"{k}={v:g}" for k, v in geometry.items() if k != "layout")
    return f"{numbers} {geometry['layout']}" if geometry.get("layout", "ramp") != "ramp" else numbers
