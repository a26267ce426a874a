"""The quick start's scripts: .ci/run is the README's test command, .ci/activate enters .venv,
exit codes propagate, and .venv stays out of git, DVC and pytest's collection."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CI = ROOT / ".ci"
PREFIX = "bash .ci/install && . .ci/activate && "


def _quick_start_commands() -> list[str]:
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    return [line.split("#", 1)[0].strip() for line in block.splitlines() if line.strip()]


def test_readme_quick_start_sets_everything_up_and_ci_runs_its_test_command():
    repro, test = _quick_start_commands()
    assert repro == PREFIX + "dvc repro"
    assert test == PREFIX + "python -m pytest"
    run = [ln for ln in (CI / "run").read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert run[-1] == test  # the last command: its status is the script's
    assert "set -euo pipefail" in run and "export DVC_NO_ANALYTICS=1" in run


def test_scripts_parse_and_torch_is_pinned_to_the_cpu_build():
    for name in ("install", "activate", "run"):
        subprocess.run(["bash", "-n", str(CI / name)], check=True)
    install = (CI / "install").read_text()
    # PyPI's Linux torch==X is the CUDA build (several GB): every Linux install of torch pins "+cpu".
    linux = [ln for ln in install.splitlines() if "pip install" in ln and "torch==" in ln and "Darwin" not in ln
             and "macOS" not in ln]
    assert linux and all('torch==$TORCH+cpu"' in ln for ln in linux), linux


def _fake_project(tmp_path: Path, install_rc: int, pytest_rc: int) -> Path:
    """A project whose install exits ``install_rc`` and whose .venv's python exits ``pytest_rc``."""
    proj = tmp_path / "proj"
    (proj / ".ci").mkdir(parents=True)
    shutil.copy2(CI / "run", proj / ".ci" / "run")
    shutil.copy2(CI / "activate", proj / ".ci" / "activate")
    (proj / ".ci" / "install").write_text(f"echo installed > installed.txt\nexit {install_rc}\n")
    bin_ = proj / ".venv" / "bin"
    bin_.mkdir(parents=True)
    (bin_ / "activate").write_text(f'VIRTUAL_ENV="{proj}/.venv"; export VIRTUAL_ENV; PATH="{bin_}:$PATH"\n')
    (bin_ / "python").write_text(f'#!/bin/sh\necho "$DVC_NO_ANALYTICS $*" > ran.txt\nexit {pytest_rc}\n')
    (bin_ / "python").chmod(0o755)
    return proj


def _clean_env() -> dict:
    return {k: v for k, v in os.environ.items() if k != "VIRTUAL_ENV"}


@pytest.mark.parametrize("install_rc, pytest_rc, rc", [(0, 0, 0), (0, 3, 3), (5, 0, 5)])
def test_ci_run_propagates_the_exit_status(tmp_path, install_rc, pytest_rc, rc):
    proj = _fake_project(tmp_path, install_rc, pytest_rc)
    p = subprocess.run(["bash", str(proj / ".ci" / "run")], cwd=tmp_path, env=_clean_env(),
                       capture_output=True, text=True)
    assert p.returncode == rc, p.stderr
    assert (proj / "installed.txt").exists()
    ran = proj / "ran.txt"
    if install_rc:
        assert not ran.exists()  # nothing runs after a failed install
    else:
        assert ran.read_text().strip() == "1 -m pytest"  # .venv's python, with analytics off


def test_activate_enters_dot_venv_from_any_directory_and_keeps_your_own_env(tmp_path):
    proj = _fake_project(tmp_path, 0, 0)
    src = f". {proj}/.ci/activate"
    out = subprocess.run(["bash", "-c", f'{src} && echo "$VIRTUAL_ENV" && command -v python'], cwd=tmp_path,
                         env=_clean_env(), capture_output=True, text=True, check=True).stdout.split()
    assert out == [f"{proj}/.venv", f"{proj}/.venv/bin/python"]
    mine = dict(_clean_env(), VIRTUAL_ENV="/somewhere/mine")
    out = subprocess.run(["bash", "-c", f'{src} && echo "$VIRTUAL_ENV"'], cwd=tmp_path, env=mine,
                         capture_output=True, text=True, check=True).stdout.split()
    assert out == ["/somewhere/mine"]
    shutil.rmtree(proj / ".venv")
    p = subprocess.run(["bash", "-c", f"{src} && echo entered"], cwd=tmp_path, env=_clean_env(),
                       capture_output=True, text=True)
    assert p.returncode != 0 and "entered" not in p.stdout
    assert "run 'bash .ci/install' first" in p.stderr


def test_dot_venv_is_ignored_by_git_dvc_and_pytest():
    if (ROOT / ".git").exists() and shutil.which("git"):
        subprocess.run(["git", "check-ignore", "-q", ".venv/bin/python"], cwd=ROOT, check=True)
    assert "/.venv/" in (ROOT / ".dvcignore").read_text().splitlines()
    assert ".venv/" in (ROOT / ".gitignore").read_text().splitlines()
    dvc = subprocess.run([sys.executable, "-m", "dvc", "check-ignore", "-d", ".venv/bin/python"], cwd=ROOT,
                         env=dict(os.environ, DVC_NO_ANALYTICS="1"), capture_output=True, text=True)
    assert dvc.returncode == 0 and ".dvcignore" in dvc.stdout, dvc.stdout + dvc.stderr
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert cfg["testpaths"] == ["tests"]  # `python -m pytest` from the root collects tests/ only
    # and a path given explicitly still skips .venv: pytest's default norecursedirs has ".*"
    assert "norecursedirs" not in cfg or any(p in (".*", ".venv") for p in cfg["norecursedirs"])

