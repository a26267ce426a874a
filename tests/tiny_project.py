"""A tiny project for the stage tests: ist and stages linked, dvc.yaml copied, a random DIAYN policy, key states,
and the study's inputs written from them."""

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
    (tmp / "data" / "skills").mkdir()
    (tmp / "data" / "skills" / "skills.pt").write_bytes(b"skills")  # a stand-in: the tests that train IST write real ones
    write_study_inputs(tmp)
    return tmp


def write_study_inputs(tmp: Path) -> dict:
    """``tmp/study/inputs`` (ist.study.inputs) written from ``tmp``'s data/skills, data/collect and data/diayn;
    its record."""
    from ist.study import inputs

    return inputs.write(tmp / inputs.DIR, skills_dir=tmp / "data" / "skills", collect_dir=tmp / "data" / "collect",
                        diayn_dir=tmp / "data" / "diayn")
