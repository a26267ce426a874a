"""The studies: where each one's params, runs, inputs and reports live.

A study is a grid of units (:mod:`ist.study.plan`) trained at its own params file, apart from the
default pipeline's params.yaml, on its own inputs: an experiment on the default pipeline never
moves a study. Every command (``ist study ... --study NAME``) and stage of a study takes one
:class:`Study`; ``first`` (Table 1 with seeds) is the default.

Adding a study is one entry in :data:`STUDIES` (``Study.at("authors", "study/authors",
"reports/study/authors")``), its params file (``<root>/params.yaml``, :data:`ist.params.STUDY_SCHEMA`),
its inputs (``ist study inputs --study NAME``) and its stages in a dvc.yaml (those of
``study/dvc.yaml``, each command given ``--study NAME``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from ist.params import ParamError


@dataclass(frozen=True)
class Study:
    """One study: its name and its paths, relative to the project root (or absolute).

    ``root`` holds the study (``study/``); ``params`` its params file, ``runs`` what its units
    wrote (the only directory ``ist study train`` writes), ``inputs`` the skills and key states'
    bound its skill units train on (:mod:`ist.study.inputs`); ``reports`` its tables and figures.
    """

    name: str
    root: Path
    params: Path
    runs: Path
    inputs: Path
    reports: Path

    @classmethod
    def at(cls, name: str, root: str | Path, reports: str | Path) -> Study:
        """A study laid out below ``root``: ``params.yaml``, ``runs/``, ``inputs/``; reports in ``reports``."""
        root = Path(root)
        return cls(name, root, root / "params.yaml", root / "runs", root / "inputs", Path(reports))

    def under(self, base: str | Path) -> Study:
        """The same study in the project at ``base`` (every path below it)."""
        b = Path(base)
        return dataclasses.replace(self, **{f.name: b / getattr(self, f.name)
                                            for f in dataclasses.fields(self) if f.name != "name"})

    def load_params(self) -> dict:
        """The study's params, validated (:func:`ist.params.load_study`)."""
        from ist.params import load_study

        return load_study(self.params)


#: Every study, by name. The first is Table 1 with seeds and intervals (docs/results.md, "The study").
STUDIES: dict[str, Study] = {s.name: s for s in (
    Study.at("first", "study", "reports/study"),
    # Table 1 on the authors' published skills (pretrain.source: authors), beside the first (docs/results.md)
    Study.at("authors", "study/authors", "reports/study/authors"),
    # IST and its baselines on Walker2d's hurdles: the method apart from the cheetah (docs/results.md, "A second body")
    Study.at("walker2d", "study/walker2d", "reports/study/walker2d"),
)}
FIRST = STUDIES["first"]


def get(name: str | Study) -> Study:
    """The study called ``name``; a ParamError names the known ones."""
    if isinstance(name, Study):
        return name
    if name not in STUDIES:
        raise ParamError(f"--study: unknown study {name!r}; allowed: {', '.join(STUDIES)}")
    return STUDIES[name]
