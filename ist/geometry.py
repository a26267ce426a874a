"""The target envs' geometry as params give it: names, defaults, ranges, and the check of a level's keywords.

Pure Python (no MuJoCo): the params check (:mod:`ist.params`) uses it before any env is built, and
:mod:`ist.envs` builds the models from what it returns.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

ENV_NAMES = ("hc", "hch", "hca", "hcu")
DEFAULT_GEOMETRY: dict[str, dict[str, float]] = {
    "hc": {},
    "hch": {"d": 2.2, "h": 0.3},
    "hca": {"u": 8.0},
    "hcu": {"h": 0.25},
}
# (low, high, low_open, high_open, unit) of each geometry parameter
BOUNDS: dict[str, dict[str, tuple[float, float, bool, bool, str]]] = {
    "hch": {"d": (2.2, 20.0, False, False, "m"), "h": (0.0, 1.0, True, False, "m")},
    "hca": {"u": (0.0, 45.0, True, True, "degrees")},
    "hcu": {"h": (0.0, 0.6, True, False, "m")},
}
# geometry keywords that take one of a few names: the first is the default, which the normalised geometry omits
HCA_LAYOUTS = ("ramp", "slab")
CHOICES: dict[str, dict[str, tuple[str, ...]]] = {"hca": {"layout": HCA_LAYOUTS}}
HURDLE_THICKNESS = 0.2
SLAB_MIN_SLOPE = 8.0  # degrees: below it the slab's near upper edge stands more than 1.6 cm above the floor


def _fmt_interval(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def validate_geometry(name: str, **geometry: Any) -> dict[str, Any]:
    """Check an env's geometry without building it; return it normalised (floats, defaults filled).

    A keyword of names (``hca``'s ``layout``) is kept only when it is not its default, so the
    default's geometry is what it was before the keyword existed (``{"u": 8.0}``).

    Raises:
        ValueError: unknown env name, unknown keyword, a value that is not a number (a string
            such as ``'0.3'`` and a bool are not) or one out of range, a layout not in
            ``HCA_LAYOUTS``; the message names the parameter and its allowed values, e.g.
            ``hch: h must be in (0, 1] m, got -0.1``.
    """
    if name not in ENV_NAMES:
        raise ValueError(f"env name must be one of {list(ENV_NAMES)}, got {name!r}")
    bounds = BOUNDS.get(name, {})
    choices = CHOICES.get(name, {})
    unknown = sorted(set(geometry) - set(bounds) - set(choices))
    if unknown:
        allowed = sorted(set(bounds) | set(choices)) if bounds else "none"
        raise ValueError(f"{name}: unknown geometry keyword(s) {unknown}; allowed: {allowed}")
    picked: dict[str, str] = {}
    for key, names in choices.items():
        raw = geometry.get(key, names[0])
        if not isinstance(raw, str) or raw not in names:
            raise ValueError(f"{name}: {key} must be one of {', '.join(names)}, got {raw!r}")
        picked[key] = raw
    out: dict[str, Any] = {}
    for key, (lo, hi, lo_open, hi_open, unit) in bounds.items():
        raw = geometry.get(key, DEFAULT_GEOMETRY[name][key])
        interval = _fmt_interval(lo, hi, lo_open, hi_open)
        # a number, not text that looks like one ('0.3' from a quoted YAML value) nor a bool (numpy's bool is
        # no numbers.Real, Python's is)
        if isinstance(raw, bool) or not isinstance(raw, numbers.Real):
            raise ValueError(f"{name}: {key} must be a number in {interval} {unit}, got {raw!r}")
        val = float(raw)
        ok = math.isfinite(val) and (val > lo if lo_open else val >= lo) and (val < hi if hi_open else val <= hi)
        if not ok:
            raise ValueError(f"{name}: {key} must be in {interval} {unit}, got {raw!r}")
        out[key] = val
    if picked.get("layout") == "slab" and not SLAB_MIN_SLOPE <= out["u"] < BOUNDS["hca"]["u"][1]:
        raise ValueError(f"{name}: u must be in [{SLAB_MIN_SLOPE:g}, {BOUNDS['hca']['u'][1]:g}) degrees with layout "
                         f"slab (below {SLAB_MIN_SLOPE:g} the slab's near end stands above the floor), got {out['u']!r}")
    out.update({k: v for k, v in picked.items() if v != choices[k][0]})
    if name == "hch":
        far_face = hurdle_x(out["d"]) + HURDLE_THICKNESS / 2
        if out["d"] <= far_face:  # cannot happen with the rule and d >= 2.2; kept as the contract
            raise ValueError(f"hch: d must lie past the hurdle's far face x = {far_face:g} m, got {out['d']!r}")
    return out


def hurdle_x(d: float) -> float:
    """Centre x of the HCH hurdle for finish line ``d``: 1.0 + 0.5 (d - 2.2) (authors: 1.0 at 2.2, 1.5 at 3.2)."""
    return 1.0 + 0.5 * (d - 2.2)
