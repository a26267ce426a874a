"""What the stage scripts share: where resumable checkpoints live, and upstream checks."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

CHECKPOINT_DIR = Path("data/.checkpoints")


def code_digest(stage: str, dvc_yaml: str | Path = "dvc.yaml") -> str:
    """A digest of the Python code a stage depends on: every ``.py`` file among its dvc.yaml deps.

    A dep that is a directory contributes the ``.py`` files under it (``ist/sac/``); data deps
    contribute nothing. Any edit to the stage's code changes the digest.
    """
    import yaml

    spec = yaml.safe_load(Path(dvc_yaml).read_text())["stages"][stage]
    h = hashlib.sha1()
    for dep in sorted(str(d) for d in spec.get("deps", [])):
        path = Path(dep)
        files = [path] if path.suffix == ".py" else sorted(path.rglob("*.py")) if path.is_dir() else []
        for f in files:
            h.update(str(f).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def checkpoint_path(stage: str, *key: Any) -> Path:
    """A resumable checkpoint outside the stage's DVC outputs (DVC deletes those before a run).

    Keyed by the stage, whatever params it depends on and the digest of its code
    (:func:`code_digest`), so a run with other params or changed code never resumes from a
    stale checkpoint. The stage deletes it once its outputs are written.
    """
    key = (*key, code_digest(stage))
    digest = hashlib.sha1(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:12]
    path = CHECKPOINT_DIR / f"{stage}-{digest}.pt"
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def require(path: str | Path, stage: str) -> Path:
    """Fail with what writes it when an upstream output is missing.

    ``stage``: the DVC stage that writes ``path`` (``distill_skills``), or the command that does (a
    name with a space: ``ist study inputs``).
    """
    path = Path(path)
    if not path.exists():
        if " " in stage:
            raise SystemExit(f"error: {path} is missing: write it first (`{stage}`)")
        raise SystemExit(f"error: {path} is missing: run the upstream stage first (`dvc repro {stage}`)")
    return path


#: The environment variable naming a file to which :func:`run_stage` appends, as one JSON line, the stage
#: script that ran and every module of ``ist`` it had imported by the end (the tests check each stage's
#: dvc.yaml deps against it).
IMPORTS_LOG = "IST_IMPORTS_LOG"


def ist_modules() -> list[str]:
    """The files of the ``ist`` modules imported so far in this process, relative to the project root."""
    import sys

    root = Path(__file__).resolve().parent.parent
    out = set()
    for name, mod in list(sys.modules.items()):
        f = getattr(mod, "__file__", None)
        if (name == "ist" or name.startswith("ist.")) and f:
            out.add(Path(f).resolve().relative_to(root).as_posix())
    return sorted(out)


def run_stage(main, *args):
    """Run a stage's (or a command's) ``main`` and return what it returns; a bad parameter, or an input made on
    another body (:class:`ist.bodies.BodyMismatch`), ends it with one line naming the key or the file (exit 2). With :data:`IMPORTS_LOG` set, the ``ist`` modules it imported are
    appended to that file."""
    import os
    import sys

    from ist.bodies import BodyMismatch
    from ist.params import ParamError

    try:
        return main(*args)
    except (ParamError, BodyMismatch) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    finally:
        if os.environ.get(IMPORTS_LOG):
            with open(os.environ[IMPORTS_LOG], "a") as f:
                f.write(json.dumps({"script": Path(sys.argv[0]).as_posix(), "args": sys.argv[1:],
                                    "modules": ist_modules()}) + "\n")


class output_dir:
    """Write a stage's output directory beside it, then swap it in whole on success.

    The dvc.yaml outs are ``persist: true`` (DVC leaves them in place), so a stage that fails, on
    a bad parameter or half way through, leaves the previous complete output as it was.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.tmp = self.path.with_name(f".{self.path.name}.partial")

    def __enter__(self) -> Path:
        import shutil

        shutil.rmtree(self.tmp, ignore_errors=True)
        self.tmp.mkdir(parents=True)
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        import shutil

        if exc_type is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return
        old = self.path.with_name(f".{self.path.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        if self.path.exists():
            self.path.rename(old)
        self.tmp.rename(self.path)
        shutil.rmtree(old, ignore_errors=True)
