"""Reading the study: every run below the runs root as a :class:`Run` (layout: :mod:`ist.study`)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ist.io import read_json, read_tsv
from ist.study.plan import format_alpha


@dataclass(frozen=True, eq=False)
class Run:
    """One transfer run as the study reads it: its training episodes' success flags, returns and lengths."""

    alpha: str
    method: str
    family: str
    level: str
    seed: int
    geometry: Mapping[str, float]
    success: np.ndarray
    returns: np.ndarray
    lengths: np.ndarray
    eval_success_rate: float
    max_steps: int | None
    path: Path
    summary: Mapping[str, Any] = field(default_factory=dict)

    @property
    def success_rate(self) -> float:
        """The paper's: successful training episodes over all of them."""
        return float(self.success.mean())

    @property
    def mean_return(self) -> float:
        return float(self.returns.mean())

    @property
    def episodes(self) -> int:
        return int(len(self.success))

    @property
    def threads(self) -> int:
        """The torch threads it trained at (its summary's ``threads``; 1, the study's, where unrecorded):
        a replay of its policy runs at this count, since another rounds its matmuls otherwise."""
        return int(self.summary.get("threads", 1))


_SEED_DIR = re.compile(r"seed(\d+)$")


def _alpha_of(rel: Path, summary: Mapping[str, Any], default: Any = None) -> str:
    for part in rel.parts:
        if part.startswith("alpha-"):
            return format_alpha(part[len("alpha-"):])
    if "alpha" in summary:
        return format_alpha(summary["alpha"])
    if default is not None:
        return format_alpha(default)
    raise ValueError(f"{rel}: no alpha-<a> directory above the run and no 'alpha' in its summary.json")


def load_runs(root: str | Path, alpha: Any = None) -> list[Run]:
    """Every run below the study runs root (layout: this module's docstring); [] when ``root`` is missing.

    ``alpha``: the temperature of runs whose path and summary name none (the transfer stage's
    ``data/transfer/<method>/<level>/seed<s>``: its params' ``transfer.alpha``); without it such a
    run is an error. A run is a ``seed<s>/`` directory with ``summary.json`` and ``episodes.tsv``. Its success
    flags, returns and lengths are read from ``episodes.tsv``; the summary's ``success_rate`` must agree
    with them (a ValueError otherwise), and two runs of one (alpha, method, level, seed) are an error.
    """
    root = Path(root)
    if not root.exists():
        return []
    runs: list[Run] = []
    seen: dict[tuple, Path] = {}
    for summary_path in sorted(root.rglob("summary.json")):
        run_dir = summary_path.parent
        rel = run_dir.relative_to(root)
        # episodes-<n>/: a study's runs at another number of episodes (study.budget), read with that root
        if any(p.startswith((".", "episodes-")) for p in rel.parts) or not _SEED_DIR.match(run_dir.name):
            continue
        s = read_json(summary_path)
        episodes_path = run_dir / "episodes.tsv"
        if not episodes_path.exists():
            raise ValueError(f"{run_dir}: summary.json without episodes.tsv")
        rows = read_tsv(episodes_path)
        if not rows:
            raise ValueError(f"{episodes_path}: no training episodes")
        success = np.array([int(float(r["success"])) for r in rows], dtype=np.int64)
        returns = np.array([float(r["return"]) for r in rows], dtype=float)
        lengths = np.array([int(float(r["length"])) for r in rows], dtype=np.int64)
        if "success_rate" in s and abs(float(s["success_rate"]) - success.mean()) > 1e-9:
            raise ValueError(f"{run_dir}: summary.json success_rate {s['success_rate']} disagrees with "
                             f"episodes.tsv ({success.sum()}/{len(success)})")
        seed = int(s.get("seed", _SEED_DIR.match(run_dir.name).group(1)))
        run = Run(alpha=_alpha_of(rel, s, alpha), method=str(s["method"]), family=str(s["family"]), level=str(s["level"]),
                  seed=seed, geometry=dict(s.get("geometry", {})), success=success, returns=returns,
                  lengths=lengths,
                  eval_success_rate=float(s.get("eval_success_rate", math.nan)),
                  max_steps=int(s["max_steps"]) if "max_steps" in s else None, path=run_dir, summary=s)
        key = (run.alpha, run.method, run.level, run.seed)
        if key in seen:
            raise ValueError(f"two runs of alpha={run.alpha} {run.method} {run.level} seed {run.seed}: "
                             f"{seen[key]} and {run_dir}")
        seen[key] = run_dir
        runs.append(run)
    return runs
