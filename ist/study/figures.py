"""The study's figures: return (Fig. 7) and success rate over training, a band over seeds, one panel a level."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ist.io import atomic_path  # noqa: E402
from ist.report import FAMILY_LABELS, METHOD_LABELS, smooth  # noqa: E402
from ist.study.load import Run  # noqa: E402
from ist.study.plan import Level, format_alpha  # noqa: E402
from ist.study.tables import _method_key  # noqa: E402


def _save(fig, path: str | Path) -> Path:
    try:
        return atomic_path(path, lambda tmp: fig.savefig(tmp, dpi=110, bbox_inches="tight"), suffix=Path(path).suffix)
    finally:
        plt.close(fig)


def _band_panels(series: Mapping[str, Mapping[str, list[np.ndarray]]], levels: Sequence[Level], path: str | Path,
                 title: str, ylabel: str, window: int, ylim: tuple[float, float] | None = None) -> Path:
    """Panels (one a level) of one line a method: the mean over seeds of the smoothed curves, band = ± s.e.

    One legend for the figure (a per-axes legend at ``loc="best"`` costs seconds of layout search).
    """
    fig, axes = plt.subplots(1, len(levels), figsize=(4.6 * len(levels), 3.4), squeeze=False)
    handles: dict[str, Any] = {}
    colors = {m: f"C{i}" for i, m in enumerate(sorted(series, key=_method_key))}
    for ax, lv in zip(axes[0], levels, strict=True):
        n_seeds = []
        for method in sorted(series, key=_method_key):
            curves = [smooth(c, window) for c in series[method].get(lv.name, []) if len(c)]
            if not curves:
                continue
            n = min(len(c) for c in curves)
            stack = np.stack([c[:n] for c in curves])
            x = np.arange(1, n + 1)
            mean = stack.mean(0)
            line, = ax.plot(x, mean, color=colors[method], lw=1.3)
            if len(curves) > 1:
                se = stack.std(0, ddof=1) / np.sqrt(len(curves))
                ax.fill_between(x, mean - se, mean + se, color=colors[method], alpha=0.2, lw=0)
            handles.setdefault(METHOD_LABELS.get(method, method), line)
            n_seeds.append(len(curves))
        seeds = "" if not n_seeds else (f", {n_seeds[0]} seeds" if len(set(n_seeds)) == 1
                                        else f", {min(n_seeds)}-{max(n_seeds)} seeds")
        ax.set(xlabel="training episode", ylabel=ylabel,
               title=f"{FAMILY_LABELS.get(lv.family, lv.family)} {lv.label}{seeds}")
        if ylim is not None:
            ax.set_ylim(*ylim)
        if not n_seeds:
            ax.text(0.5, 0.5, "not run", ha="center", va="center", transform=ax.transAxes, color="gray")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    if handles:
        fig.legend(list(handles.values()), list(handles), loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    return _save(fig, path)


def _by_method_level(runs: Iterable[Run], alpha: str, attr: str) -> dict[str, dict[str, list[np.ndarray]]]:
    out: dict[str, dict[str, list[np.ndarray]]] = {}
    for r in sorted(runs, key=lambda r: r.seed):
        if r.alpha == alpha:
            out.setdefault(r.method, {}).setdefault(r.level, []).append(np.asarray(getattr(r, attr), dtype=float))
    return out


#: What :func:`plot_curves` draws: the Run attribute, the y label, the trailing window, the y range, the title's words.
CURVES: dict[str, tuple[str, str, int, tuple[float, float] | None, str]] = {
    "return": ("returns", "return", 10, None, "return per training episode (trailing mean of {w}"),
    "success": ("success", "success rate", 20, (-0.03, 1.03), "success rate over training (trailing {w} episodes"),
}


def plot_curves(runs: Iterable[Run], levels: Sequence[Level], path: str | Path, *, kind: str = "return",
                alpha: str = "auto", window: int | None = None) -> Path:
    """One family's panels (one a level) of ``kind`` per training episode, each method's mean over seeds ± s.e.

    ``kind="return"``: Fig. 7, the return (trailing mean over ``window``, default 10);
    ``kind="success"``: the success rate over training (trailing ``window`` episodes, default 20).
    """
    if kind not in CURVES:
        raise ValueError(f"kind must be one of {', '.join(CURVES)}, got {kind!r}")
    attr, ylabel, default_window, ylim, words = CURVES[kind]
    window = default_window if window is None else window
    fam = FAMILY_LABELS.get(levels[0].family, levels[0].family) if levels else ""
    return _band_panels(_by_method_level(runs, format_alpha(alpha), attr), levels, path,
                        f"{fam}, alpha {format_alpha(alpha)}: {words.format(w=window)}; "
                        "line = mean over seeds, band = ± standard error)", ylabel, window, ylim=ylim)


def figure_files(alpha: str, family: str) -> tuple[str, str]:
    """The names of one temperature's and family's figures: ``return_<alpha>_<family>.png``, ``success_...``."""
    a = format_alpha(alpha)
    return f"return_{a}_{family}.png", f"success_{a}_{family}.png"
