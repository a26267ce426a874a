"""What the stage scripts share: where resumable checkpoints live, and upstream checks."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

CHECKPOINT_DIR = Path("data/.checkpoints")


def checkpoint_path(stage: str, *key: Any) -> Path:
    """A resumable checkpoint outside the stage's DVC outputs (DVC deletes those before a run).

    Keyed by the stage and whatever params it depends on, so a run with other params never
    resumes from a stale checkpoint. The stage deletes it once its outputs are written.
    """
    digest = hashlib.sha1(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:12]
    path = CHECKPOINT_DIR / f"{stage}-{digest}.pt"
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def require(path: str | Path, stage: str) -> Path:
    """Fail with the stage to run when an upstream output is missing."""
    path = Path(path)
    if not path.exists():
        raise SystemExit(f"error: {path} is missing: run the upstream stage first (`dvc repro {stage}`)")
    return path


def run_stage(main, *args) -> None:
    """Run a stage's ``main``; a bad parameter ends it with one line naming the key (exit 2)."""
    import sys

    from ist.params import ParamError

    try:
        main(*args)
    except ParamError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
