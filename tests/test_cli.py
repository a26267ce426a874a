"""The `ist` console script (ist.cli): every subcommand listed with one line, each with its --help, and a bad
argument or a bad param ends it with one `error:` line and exit status 2."""

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from ist import cli

ROOT = Path(__file__).resolve().parents[1]


def _ist(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "ist", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=120)


def test_the_console_script_is_ist_cli_main():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {"ist": "ist.cli:main"}
    installed = Path(sys.executable).parent / "ist"  # .ci/install's pip install -e puts it beside python
    if installed.exists():
        p = subprocess.run([str(installed), "--help"], capture_output=True, text=True, timeout=60)
        assert p.returncode == 0 and "ist study train" in p.stdout


def test_help_lists_every_subcommand_with_one_line():
    p = _ist("--help")
    assert p.returncode == 0 and p.stderr == ""
    words = [w for w, *_ in cli.COMMANDS]
    assert {"study list", "study train", "study compare", "study reach", "study rebuilt train", "study rebuilt compare",
            "study inputs", "study flat", "study front", "authors inspect"} == set(words)
    lines = p.stdout.splitlines()
    for w, line, *_ in cli.COMMANDS:
        (row,) = [ln for ln in lines if ln.split(None, len(w.split()) + 1)[:len(w.split()) + 1] == ["ist", *w.split()]]
        assert row.rstrip().endswith(line), row  # its one line, on the same line


@pytest.mark.parametrize("words", [w for w, *_ in cli.COMMANDS] + ["study", "study rebuilt", "authors"])
def test_every_subcommand_has_its_help(words):
    with pytest.raises(SystemExit) as e:
        cli.main([*words.split(), "--help"])
    assert e.value.code == 0


@pytest.mark.parametrize("args, message", [
    (["study", "trian"], r"^error: ist study: argument COMMAND: invalid choice: 'trian'"),
    (["study", "train"], r"^error: ist study train: the following arguments are required: UNIT"),
    (["study", "train", "auto-ist-hch", "--lvl", "x"], r"^error: ist: unrecognized arguments: --lvl x"),
    (["study", "rebuilt", "train", "sac", "hch_d2.2_h0.3"], r"^error: ist study rebuilt train: argument method: "),
    (["study", "list", "--study", "nope"], r"^error: --study: unknown study 'nope'; allowed: first"),
    (["study", "train", "auto-ppo-hch"], r"^error: unknown study unit 'auto-ppo-hch'; allowed: auto-ist-hch, "),
    (["study", "reach", "--families", "hcx"], r"^error: --families: unknown hcx; allowed: hch, hca, hcu$"),
    ([], r"^error: ist: the following arguments are required: COMMAND"),
])
def test_a_bad_argument_is_one_error_line_and_exit_status_2(args, message):
    p = _ist(*args)
    assert p.returncode == 2 and p.stdout == ""
    assert len(p.stderr.splitlines()) == 1 and "Traceback" not in p.stderr, p.stderr
    import re

    assert re.match(message, p.stderr), p.stderr


def test_python_m_ist_lists_the_units_of_the_first_study():
    p = _ist("study", "list")
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert len(lines) == 18 and lines[0].split()[:4] == ["auto-ist-hch", "3/3", "levels", "(complete)"]
    # the grid is complete, every unit committed data; its budget's two units (1,000 episodes) are to train
    grid = [ln for ln in lines if not ln.startswith("1000ep-")]
    assert len(grid) == 16 and all("(complete)" in ln for ln in grid)
    assert [ln.split()[:2] for ln in lines if ln.startswith("1000ep-")] == [["1000ep-auto-ist-hch", "0/1"],
                                                                            ["1000ep-auto-pss-hch", "0/1"]]
