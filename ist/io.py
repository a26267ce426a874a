"""Atomic output helpers: a stage never leaves a half-written file that DVC would cache."""

from __future__ import annotations

import csv
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping



def atomic_path(path: str | os.PathLike, write: Callable[[str], None], suffix: str = ".tmp") -> Path:
    """Call ``write(tmp)`` on a temporary path beside ``path``, then rename it into place.

    ``suffix`` lets writers that pick a format from the file name (matplotlib, imageio) see it.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; outputs are for everyone to read
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _atomic(path: str | os.PathLike, write: Callable[[Any], Any], mode: str = "w") -> Path:
    def to_path(tmp: str) -> None:
        with open(tmp, mode) as f:
            write(f)

    return atomic_path(path, to_path)


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically."""
    return _atomic(path, lambda f: (json.dump(obj, f, indent=2, sort_keys=True), f.write("\n")))


def read_json(path: str | os.PathLike) -> Any:
    with open(path) as f:
        return json.load(f)


def write_tsv(path: str | os.PathLike, rows: Iterable[Mapping[str, Any]], fieldnames: list[str] | None = None) -> Path:
    """Write dict rows as a tab-separated file with a header row (DVC plots read it)."""
    rows = list(rows)
    if fieldnames is None:
        fieldnames = list(rows[0].keys()) if rows else []

    def write(f):
        w = csv.DictWriter(f, fieldnames=fieldnames, delimiter="\t", lineterminator="\n")
        w.writeheader()
        w.writerows(rows)

    return _atomic(path, write)


def read_tsv(path: str | os.PathLike) -> list[dict[str, str]]:
    with open(path) as f:
        return list(csv.DictReader(f, delimiter="\t"))


def save_torch(path: str | os.PathLike, obj: Any) -> Path:
    """``torch.save`` through a temporary file and a rename."""
    import torch

    return _atomic(path, lambda f: torch.save(obj, f), mode="wb")


def load_torch(path: str | os.PathLike, map_location: Any = "cpu") -> Any:
    """Load a checkpoint written by :func:`save_torch` (tensors and plain containers only)."""
    import torch

    return torch.load(path, map_location=map_location, weights_only=True)


def save_npz(path: str | os.PathLike, **arrays: Any) -> Path:
    """``numpy.savez`` (uncompressed: these arrays are float noise) through a rename."""
    import numpy as np

    return _atomic(path, lambda f: np.savez(f, **arrays), mode="wb")


def load_npz(path: str | os.PathLike) -> dict:
    import numpy as np

    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write a text file atomically."""
    return _atomic(path, lambda f: f.write(text))
