"""What a study unit records beside its runs: the code it ran (commit), and the machine (CPU, device, threads).

Units run on whatever machine the project has at the time (CPUs with and without AMX, a GPU);
fp32 results of one commit differ between them only by float rounding, and the record says which
made each run. The derived inputs are another matter: ``dvc repro`` of collect_states_actions,
pca_fastica and distill_skills on an AVX2-only AMD EPYC wrote other key states and other distilled
skills than the Xeons' (distillation test NMSE 0.068 against 0.057; both Xeons, with AMX and without,
wrote dvc.lock's), since the rounding of a forward pass changes a rollout's path. So a skill method's
unit trains on the study's own copy of one build, in git (:mod:`ist.study.inputs`), on any CPU.
"""

from __future__ import annotations

import platform
import subprocess
from pathlib import Path
from typing import Any


def training_path(study) -> tuple[str, ...]:
    """What a unit of ``study`` (:class:`ist.study.studies.Study`) is a function of: the code, the study's
    params file and its inputs. ``ist study train`` refuses to start while any of these differs from the
    commit it would record (``git status``)."""
    return ("ist", str(study.params), str(study.inputs), "data/authors")  # ist_published reads data/authors


def git(*args: str, cwd: str | Path = ".", strip: bool = True) -> str | None:
    """``git <args>``'s output (stripped unless ``strip=False``); None outside a git work tree (or without git)."""
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() if strip else out.stdout


def uncommitted(paths: tuple[str, ...], cwd: str | Path = ".") -> list[str]:
    """The files among ``paths`` that differ from HEAD or are untracked (``git status --porcelain``); [] outside git."""
    out = git("status", "--porcelain", "--untracked-files=all", "--", *paths, cwd=cwd, strip=False)
    return [line[3:] for line in out.splitlines() if line.strip()] if out else []


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), with ``+AMX`` where it has AMX tiles (bf16 products in hardware)."""
    info: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            info.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    name = info.get("model name") or platform.processor() or platform.machine()
    return name + (" +AMX" if "amx_tile" in info.get("flags", "").split() else "")


def device_name(device: str) -> str:
    """``cpu``, or the GPU's name when ``device`` (the params': auto | cpu | cuda) resolves to CUDA."""
    import torch

    if device == "cpu" or not torch.cuda.is_available():
        return "cpu"
    return f"cuda: {torch.cuda.get_device_name(0)}"


def machine_record(params: dict[str, Any]) -> dict[str, Any]:
    """The fields every run of a unit records: commit, dtype, threads, CPU model, device, torch version."""
    import os

    import torch

    tp = params["transfer"]
    return {"commit": git("rev-parse", "HEAD") or "unknown", "dtype": tp["dtype"], "threads": tp["threads"],
            "cpu": cpu_model(), "cpus": os.cpu_count(), "device": device_name(params["device"]),
            "torch": torch.__version__}
