"""A tiny project for the stage tests: ist and stages linked, dvc.yaml copied, a random DIAYN policy, key states."""

from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def save_tiny_diayn(path: Path, n_skills: int = 4) -> Path:
    """A random DIAYN skill policy in data/diayn's format (``path/policy.pt``); returns ``path``."""
    from ist.io import save_torch
    from ist.sac import SAC, SACConfig

    torch.manual_seed(1)
    agent = SAC(17 + n_skills, 6, SACConfig(hidden_sizes=(16,), buffer_size=1, compile=False, device="cpu"))
    save_torch(path / "policy.pt", {"actor": agent.actor.state_dict(), "n_skills": n_skills, "hidden_sizes": [16],
                                    "obs_dim": 17 + n_skills, "act_dim": 6})
    return path


def link_project(tmp: Path) -> Path:
    """Lay out the tiny project at ``tmp`` (once: a second call leaves it as it is); returns ``tmp``."""
    if (tmp / "dvc.yaml").exists():
        return tmp
    tmp.mkdir(parents=True, exist_ok=True)
    for name in ("ist", "stages"):
        (tmp / name).symlink_to(ROOT / name)
    (tmp / "dvc.yaml").write_bytes((ROOT / "dvc.yaml").read_bytes())
    save_tiny_diayn(tmp / "data" / "diayn")
    (tmp / "data" / "collect").mkdir(parents=True)
    np.savez(tmp / "data" / "collect" / "data.npz", states=np.random.default_rng(0).normal(0, 0.3, (64, 17)))
    return tmp


def lock_derived_inputs(tmp: Path) -> None:
    """Make ``tmp`` a git + DVC project whose dvc.lock records the three skill stages over stand-in outputs.

    ``data/collect`` (the key states above), ``data/ica/ica.npz`` and ``data/skills/skills.pt`` (a few
    bytes each) are committed as the lock's outputs, so ``dvc status`` of those stages is clean until
    a test rewrites one of them (a rebuild on another CPU).
    """
    import os
    import subprocess

    import yaml

    env = {**os.environ, "DVC_NO_ANALYTICS": "1"}
    (tmp / "dvc.yaml").write_text(yaml.safe_dump({"stages": {
        "collect_states_actions": {"cmd": "true", "outs": ["data/collect"]},
        "pca_fastica": {"cmd": "true", "deps": ["data/collect"], "outs": ["data/ica"]},
        "distill_skills": {"cmd": "true", "deps": ["data/collect", "data/ica"], "outs": ["data/skills"]}}}))
    for d, name in (("ica", "ica.npz"), ("skills", "skills.pt")):
        (tmp / "data" / d).mkdir(exist_ok=True)
        (tmp / "data" / d / name).write_bytes(d.encode())
    for cmd in (["git", "init", "-q"], ["dvc", "init", "-q"], ["dvc", "commit", "-f", "-q"], ["git", "add", "-A"],
                ["git", "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "tiny"]):
        out = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stdout + out.stderr
