"""The order and the headers of a table of runs' rows (ist.study.reach, ist.study.shared): Table 1's levels
first, then the others a study's runs hold (the slab's), each named as Table 1 names a level."""

from __future__ import annotations

from typing import Any, Iterable, Mapping

from ist.report import FAMILY_LABELS, level_label
from ist.study.plan import study_levels


def level_places(params: Mapping[str, Any], runs: Iterable[Any]) -> dict[str, tuple]:
    """Where each level sorts in a table of runs (``runs``: :class:`ist.study.load.Run`): the study's Table 1
    levels first, in its order, then the others its runs hold (the slab's) by their geometry's numbers."""
    levels = study_levels(params)
    places: dict[str, tuple] = {lv.name: (i, ()) for i, lv in enumerate(levels)}
    for r in runs:
        places.setdefault(r.level, (len(levels), tuple(v for k, v in sorted(r.geometry.items()) if k != "layout")))
    return places


def level_labels(runs: Iterable[Any]) -> dict[str, str]:
    """Each run's level as a table's header names it: ``HCH d=2.2 h=0.3``, ``HCA u=8° slab``."""
    return {r.level: f"{FAMILY_LABELS[r.family]} {level_label(dict(r.geometry))}" for r in runs}
