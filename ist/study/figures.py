"""The study's figures: return (Fig. 7) and success rate over training, a band over seeds, one panel a level."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ist.io import atomic_path  # noqa: E402
from ist.methods import colour  # noqa: E402
from ist.report import FAMILY_LABELS, METHOD_LABELS, smooth  # noqa: E402
from ist.study.load import Run  # noqa: E402
from ist.study.plan import Level, format_alpha  # noqa: E402
from ist.study.tables import _method_key  # noqa: E402


def _save(fig, path: str | Path) -> Path:
    try:
        return atomic_path(path, lambda tmp: fig.savefig(tmp, dpi=110, bbox_inches="tight"), suffix=Path(path).suffix)
    finally:
        plt.close(fig)


def on_env_steps(curves: Sequence[np.ndarray], ends: Sequence[np.ndarray], points: int = 200
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per-episode curves on a common axis of env steps: (grid, one row a curve).

    ``ends[i]`` holds the env step at which each of curve ``i``'s episodes ended (the cumulative sum of
    its lengths). At a grid step each curve takes the value of its last episode ended by then; the grid
    runs in ``points`` even steps from the latest first episode's end to the earliest last one's, so
    every curve has a value everywhere on it.
    """
    if not curves or len(curves) != len(ends):
        raise ValueError(f"on_env_steps: {len(curves)} curves for {len(ends)} episode ends")
    lo, hi = max(float(e[0]) for e in ends), min(float(e[-1]) for e in ends)
    grid = np.linspace(lo, hi, points) if hi > lo else np.array([hi])
    rows = [np.asarray(c, dtype=float)[np.searchsorted(np.asarray(e), grid, side="right") - 1]
            for c, e in zip(curves, ends, strict=True)]
    return grid, np.stack(rows)


def _band_panels(series: Mapping[str, Mapping[str, list[np.ndarray]]], levels: Sequence[Level], path: str | Path,
                 title: str, ylabel: str, window: int, ylim: tuple[float, float] | None = None,
                 ends: Mapping[str, Mapping[str, list[np.ndarray]]] | None = None) -> Path:
    """Panels (one a level) of one line a method: the mean over seeds of the smoothed curves, band = ± s.e.

    ``ends`` (each curve's episodes' end steps, keyed as ``series``): the x axis is env steps
    (:func:`on_env_steps`), as a study with a step budget counts them; else the training episode, every
    seed cut to the shortest. One legend for the figure (a per-axes legend at ``loc="best"`` costs seconds
    of layout search).
    """
    fig, axes = plt.subplots(1, len(levels), figsize=(4.6 * len(levels), 3.4), squeeze=False)
    handles: dict[str, Any] = {}
    colors = {m: colour(m) for m in series}  # a method's own colour, whatever else is drawn (ist.methods)
    for ax, lv in zip(axes[0], levels, strict=True):
        n_seeds = []
        for method in sorted(series, key=_method_key):
            raw = series[method].get(lv.name, [])
            kept = [i for i, c in enumerate(raw) if len(c)]
            curves = [smooth(raw[i], window) for i in kept]
            if not curves:
                continue
            if ends is not None:
                x, stack = on_env_steps(curves, [ends[method][lv.name][i] for i in kept])
            else:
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
        ax.set(xlabel="env steps" if ends is not None else "training episode", ylabel=ylabel,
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
                alpha: str = "auto", window: int | None = None, note: str = "", x: str = "episodes") -> Path:
    """One family's panels (one a level) of ``kind`` over training, each method's mean over seeds ± s.e.

    ``kind="return"``: Fig. 7, the return (trailing mean over ``window``, default 10);
    ``kind="success"``: the success rate over training (trailing ``window`` episodes, default 20).
    ``x="episodes"``: per training episode; ``x="steps"``: per env step, for a study whose budget is in env
    steps (``study.steps``), where a method whose episodes end early plays more of them.
    ``note`` leads the title's words (``1,000 training episodes a run``).
    """
    if kind not in CURVES:
        raise ValueError(f"kind must be one of {', '.join(CURVES)}, got {kind!r}")
    if x not in ("episodes", "steps"):
        raise ValueError(f"x must be episodes or steps, got {x!r}")
    attr, ylabel, default_window, ylim, words = CURVES[kind]
    window = default_window if window is None else window
    fam = FAMILY_LABELS.get(levels[0].family, levels[0].family) if levels else ""
    runs = list(runs)
    ends = None
    if x == "steps":
        ends = {m: {lv: [np.cumsum(c) for c in cs] for lv, cs in by.items()}
                for m, by in _by_method_level(runs, format_alpha(alpha), "lengths").items()}
    return _band_panels(_by_method_level(runs, format_alpha(alpha), attr), levels, path,
                        f"{fam}, alpha {format_alpha(alpha)}: {note + '; ' if note else ''}{words.format(w=window)}; "
                        "line = mean over seeds, band = ± standard error)", ylabel, window, ylim=ylim, ends=ends)


def figure_files(alpha: str, family: str) -> tuple[str, str]:
    """The names of one temperature's and family's figures: ``return_<alpha>_<family>.png``, ``success_...``."""
    a = format_alpha(alpha)
    return f"return_{a}_{family}.png", f"success_{a}_{family}.png"


def budget_figure_files(episodes: int, family: str) -> tuple[str, str]:
    """The names of the budget's figures of one family: ``return_<n>ep_<family>.png``, ``success_<n>ep_...``."""
    return f"return_{int(episodes)}ep_{family}.png", f"success_{int(episodes)}ep_{family}.png"


#: The families' obstacles, under their labels in :func:`plot_rate_grid`.
FAMILY_WORDS = {"hch": "hurdles", "hca": "ramps", "hcu": "stairs"}
#: A cell of :func:`plot_rate_grid`: ``None`` (no run), ``"failure"`` (the paper's '—'), or (rate, low, high) in %,
#: ``low`` and ``high`` ``None`` where no interval exists (the paper's cells).
GridCell = tuple[float, float | None, float | None] | str | None


def plot_rate_grid(rows: Sequence[tuple[str, str, Sequence[GridCell]]], levels: Sequence[Level], path: str | Path,
                   title: str, note: str = "") -> Path:
    """A heatmap of success rates: one row a (group, label, cells), one column a level, the value in each cell.

    Each cell is coloured by its rate (0-100 %) and prints it, with its 95 % interval below where it has one;
    ``"failure"`` prints '—' on grey, ``None`` is left blank; a row without intervals (the paper's) is in italics.
    A white line separates the groups (one a method) and the families, whose names head their columns.
    """
    if any(len(cells) != len(levels) for _, _, cells in rows):
        raise ValueError(f"every row needs {len(levels)} cells, one a level")
    n_rows, n_cols = len(rows), len(levels)
    fig, ax = plt.subplots(figsize=(1.4 * n_cols + 3.8, 0.56 * n_rows + 1.8))
    cmap = matplotlib.colormaps["YlGnBu"]
    norm = matplotlib.colors.Normalize(0.0, 100.0)
    for i, (_, _, cells) in enumerate(rows):
        for j, cell in enumerate(cells):
            if cell is None:
                continue  # blank: no run
            if cell == "failure":
                ax.add_patch(plt.Rectangle((j, i), 1, 1, color="0.88"))
                ax.text(j + 0.5, i + 0.5, "—", ha="center", va="center", fontsize=11, style="italic")
                continue
            rate, lo, hi = cell
            ax.add_patch(plt.Rectangle((j, i), 1, 1, color=cmap(norm(rate))))
            ink = "white" if rate > 55 else "black"
            if lo is None or hi is None:
                ax.text(j + 0.5, i + 0.5, f"{rate:.1f}", ha="center", va="center", color=ink, fontsize=12,
                        style="italic")
            else:
                ax.text(j + 0.5, i + 0.34, f"{rate:.1f}", ha="center", va="center", color=ink, fontsize=12,
                        weight="bold")
                ax.text(j + 0.5, i + 0.74, f"[{lo:.1f}, {hi:.1f}]", ha="center", va="center", color=ink, fontsize=9.5)
    groups = [g for g, _, _ in rows]
    for i in range(1, n_rows):
        if groups[i] != groups[i - 1]:
            ax.axhline(i, color="white", lw=4)
    fams = [lv.family for lv in levels]
    for j in range(1, n_cols):
        if fams[j] != fams[j - 1]:
            ax.axvline(j, color="white", lw=4)
    ax.set_xlim(0, n_cols)
    ax.set_ylim(n_rows, 0)
    ax.set_xticks([j + 0.5 for j in range(n_cols)], [lv.label for lv in levels], fontsize=11)
    ax.xaxis.tick_top()
    ax.set_yticks([i + 0.5 for i in range(n_rows)], [label for _, label, _ in rows], fontsize=11)
    for tick, (_, _, cells) in zip(ax.get_yticklabels(), rows, strict=True):
        if all(c is None or c == "failure" or c[1] is None for c in cells):
            tick.set_style("italic")  # a row without intervals: the paper's
    ax.tick_params(length=0)
    for spine in ax.spines.values():
        spine.set_visible(False)
    starts = [j for j in range(n_cols) if j == 0 or fams[j] != fams[j - 1]]
    for k, j0 in enumerate(starts):
        j1 = starts[k + 1] if k + 1 < len(starts) else n_cols
        fam = FAMILY_LABELS.get(fams[j0], fams[j0])
        ax.text((j0 + j1) / 2, -0.75, f"{fam} ({FAMILY_WORDS[fams[j0]]})" if fams[j0] in FAMILY_WORDS else fam,
                ha="center", va="bottom", fontsize=12, weight="bold")
    ax.set_title(title, fontsize=13, pad=64, loc="left", weight="bold")
    if note:
        fig.text(0.01, 0.0, note, fontsize=10, va="top", ha="left", wrap=False)
    fig.tight_layout()
    return _save(fig, path)
