"""stages/study_unit.py: a study unit trains and writes exactly what the transfer stage would, level by level.

Tiny runs (eager SAC, 32-unit layers, 30-step episodes, one thread), in a tiny project at tmp_path.
"""

import copy
import importlib.util
import json
import subprocess
from pathlib import Path

import pytest
import torch
import yaml

from ist import executor
from ist.params import ParamError
from tiny_project import link_project

ROOT = Path(__file__).resolve().parents[1]
PARAMS = yaml.safe_load((ROOT / "params.yaml").read_text())
TINY = {"eval_episodes": 1, "max_steps": 30, "hidden_sizes": [32, 32], "batch_size": 16, "buffer_size": 400,
        "learning_starts": 20, "checkpoint_every": 1000}
STUDY = {"seeds": [0, 1], "episodes": 3, "arm_alpha": 0.5, "arm_levels": ["hch_d2.2_h0.3"], "threads": 1, "by_level": []}
LEVELS = ["hch_d2.2_h0.3", "hch_d3.2_h0.3", "hch_d3.2_h0.35"]


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _project(tmp: Path, monkeypatch, study: dict | None = None, **transfer) -> Path:
    """A tiny project: ist and stages linked, params.yaml at tiny size, a random DIAYN policy and key states."""
    link_project(tmp)
    p = copy.deepcopy(PARAMS)
    p.update(compile=False, device="cpu")
    p["transfer"].update(TINY, **transfer)
    p["study"] = {**STUDY, **(study or {})}
    (tmp / "params.yaml").write_text(yaml.safe_dump(p, sort_keys=False))
    monkeypatch.chdir(tmp)
    return tmp


def _files(d: Path) -> dict[str, bytes]:
    """The run files below ``d`` (summaries without timing and record fields)."""
    out = {}
    for f in sorted(d.rglob("*")):
        if f.is_file() and f.parent.name.startswith("seed"):
            data = f.read_bytes()
            if f.name == "summary.json":
                s = {k: v for k, v in json.loads(data).items()
                     if k not in ("updates_per_s", "wall_seconds", "finished", "unit", "commit", "dtype", "threads",
                                  "cpu", "cpus", "device", "torch")}
                data = json.dumps(s, sort_keys=True).encode()
            out[f.relative_to(d).as_posix()] = data
    return out


@pytest.fixture(scope="module")
def unit_run(tmp_path_factory):
    """auto-pst-hch trained once in a tiny project (2 seeds x 3 levels, 3 episodes a run)."""
    mp = pytest.MonkeyPatch()
    tmp = _project(tmp_path_factory.mktemp("unit") / "proj", mp)
    stage = _load("_study_unit", ROOT / "stages" / "study_unit.py")
    calls = []
    real = executor.run_shards
    mp.setattr(executor, "run_shards", lambda jobs, cfg: calls.append([j.runs for j in jobs]) or real(jobs, cfg))
    threads = torch.get_num_threads()
    stage.main(["auto-pst-hch"], allow_uncommitted=True)
    assert torch.get_num_threads() == threads
    mp.undo()
    yield tmp, stage, calls
    mp.undo()


def test_a_unit_trains_as_one_population_and_records_its_machine(unit_run):
    tmp, _, calls = unit_run
    unit = tmp / "study" / "runs" / "alpha-auto" / "pst" / "hch"
    assert len(calls) == 1 and len(calls[0]) == 1 and len(calls[0][0]) == 6  # one shard: 3 levels x 2 seeds
    summary = json.loads((unit / "summary.json").read_text())
    assert summary["unit"] == "auto-pst-hch" and len(summary["runs"]) == 6
    assert summary["transfer_params"] == {"env": "hch", "methods": ["pst"], "seeds": [0, 1], "episodes": 3,
                                          "shards": 1, "threads": 1}
    for level in LEVELS:
        for seed in (0, 1):
            run = json.loads((unit / level / f"seed{seed}" / "summary.json").read_text())
            assert run["level"] == level and run["seed"] == seed and run["members"] == 6
            assert run["dtype"] == "float32" and run["threads"] == 1 and run["device"] == "cpu"
            assert run["commit"] == "unknown" and run["cpu"] and run["wall_seconds"] > 0  # not a git repo here
            lines = (unit / level / f"seed{seed}" / "episodes.tsv").read_text().splitlines()
            assert len(lines) == 1 + 3 and lines[0].split("\t")[-1] == "success"
    assert summary["wall_seconds"] == json.loads((unit / LEVELS[0] / "seed0" / "summary.json").read_text())[
        "wall_seconds"]  # one population: its wall time once
    assert not list((tmp / "data" / ".checkpoints").glob("*"))  # every level's checkpoint removed


def test_a_unit_writes_what_the_transfer_stage_writes_at_its_params(unit_run, tmp_path, monkeypatch):
    """The unit's runs equal, byte for byte, stages/transfer.py's at the unit's transfer params."""
    tmp, _, _ = unit_run
    other = _project(tmp_path / "proj", monkeypatch, env="hch", methods=["pst"], seeds=[0, 1], episodes=3, shards=1,
                     threads=1)
    _load("_transfer_stage", ROOT / "stages" / "transfer.py").main("pst")
    unit = _files(tmp / "study" / "runs" / "alpha-auto" / "pst" / "hch")
    stage = _files(other / "data" / "transfer" / "pst")
    assert sorted(unit) == sorted(stage) and len(unit) == 6 * 4
    for name in unit:
        assert unit[name] == stage[name], name


def test_a_rerun_keeps_a_complete_unit_and_retrains_a_missing_level_to_the_same_bytes(unit_run, monkeypatch):
    """Levels on disk are kept; with one missing, the population trains again and rewrites it to the same bytes."""
    import shutil

    tmp, stage, _ = unit_run
    monkeypatch.chdir(tmp)
    unit = tmp / "study" / "runs" / "alpha-auto" / "pst" / "hch"
    before = _files(unit)
    calls = []
    real = executor.run_shards
    monkeypatch.setattr(executor, "run_shards", lambda jobs, cfg: calls.append(jobs) or real(jobs, cfg))
    stage.main(["auto-pst-hch"], allow_uncommitted=True)
    assert calls == []  # complete: nothing trains
    shutil.rmtree(unit / LEVELS[1])
    (unit / "summary.json").unlink()
    stage.main(["auto-pst-hch"], allow_uncommitted=True)
    assert len(calls) == 1 and _files(unit) == before and (unit / "summary.json").exists()


def test_a_unit_by_level_writes_each_level_when_done_and_resumes_after_the_last_one_written(tmp_path, monkeypatch):
    """study.by_level: one population a level; an interrupted unit keeps its finished levels and trains the rest."""
    tmp = _project(tmp_path / "proj", monkeypatch, study={"by_level": ["pst"]})
    stage = _load("_study_unit3", ROOT / "stages" / "study_unit.py")
    unit = tmp / "study" / "runs" / "alpha-auto" / "pst" / "hch"
    calls = []
    real = executor.run_shards

    def interrupted(jobs, cfg):
        calls.append([j.runs for j in jobs])
        if len(calls) == 2:
            raise KeyboardInterrupt  # the session ends while the second level trains
        return real(jobs, cfg)

    monkeypatch.setattr(executor, "run_shards", interrupted)
    with pytest.raises(KeyboardInterrupt):
        stage.main(["auto-pst-hch"], allow_uncommitted=True)
    assert [p.name for p in sorted(unit.iterdir())] == [LEVELS[0]] and not (unit / "summary.json").exists()
    stage.main([], declare=True)  # a level in git before its unit is complete: a dep of the tables, no stage yet
    spec = yaml.safe_load((tmp / "study" / "dvc.yaml").read_text())["stages"]
    assert "auto-pst-hch" not in spec and f"study/runs/alpha-auto/pst/hch/{LEVELS[0]}" in spec["tables"]["deps"]
    calls.clear()
    monkeypatch.setattr(executor, "run_shards", lambda jobs, cfg: calls.append([j.runs for j in jobs]) or real(jobs, cfg))
    stage.main(["auto-pst-hch"], allow_uncommitted=True)
    assert [sorted({(f, g["h"], g["d"]) for f, g, _ in c[0]}) for c in calls] == [[("hch", 0.3, 3.2)],
                                                                                   [("hch", 0.35, 3.2)]]
    assert all(len(c) == 1 and len(c[0]) == 2 for c in calls)  # one population of 2 seeds a level
    summary = json.loads((unit / "summary.json").read_text())
    assert summary["transfer_params"]["shards"] == 3 and len(summary["runs"]) == 6
    walls = {r["level"]: r["wall_seconds"] for r in summary["runs"]}
    assert summary["wall_seconds"] == pytest.approx(sum(walls.values()), abs=0.2)  # three populations, each once
    other = _project(tmp_path / "other", monkeypatch, env="hch", methods=["pst"], seeds=[0, 1], episodes=3, shards=3,
                     threads=1)
    _load("_transfer_stage3", ROOT / "stages" / "transfer.py").main("pst")
    assert _files(unit) == _files(other / "data" / "transfer" / "pst")  # as the transfer stage at shards 3


def test_declare_writes_a_frozen_stage_per_complete_unit(unit_run, monkeypatch):
    tmp, stage, _ = unit_run
    monkeypatch.chdir(tmp)
    stage.main([], declare=True)
    spec = yaml.safe_load((tmp / "study" / "dvc.yaml").read_text())["stages"]
    assert sorted(spec) == ["auto-pst-hch", "skills_alone", "tables"]
    unit = spec["auto-pst-hch"]
    assert unit["frozen"] is True and unit["wdir"] == ".." and unit["cmd"] == "python stages/study_unit.py auto-pst-hch"
    assert unit["outs"] == [{"study/runs/alpha-auto/pst/hch": {"cache": False, "persist": True}}]
    assert {"ist/transfer.py", "ist/sac", "study/inputs", "stages/study_unit.py"} <= set(unit["deps"])
    assert "data/skills" not in unit["deps"] and "data/collect" not in unit["deps"]  # rebuilt per CPU: not read
    assert "study" in unit["params"] and "transfer" in unit["params"]
    assert "study/runs/alpha-auto/pst/hch" in spec["tables"]["deps"] and "frozen" not in spec["tables"]
    lines = stage.unit_status(stage.load())
    assert len(lines) == 16 and lines[1].startswith("auto-pst-hch   3/3 levels (complete)")
    assert lines[0].startswith("auto-ist-hch   0/3 levels")


def test_bad_unit_names_and_uncommitted_code_are_refused_before_training(tmp_path, monkeypatch):
    _project(tmp_path / "proj", monkeypatch)
    stage = _load("_study_unit2", ROOT / "stages" / "study_unit.py")
    monkeypatch.setattr(executor, "run_shards", lambda *a: pytest.fail("trained"))
    with pytest.raises(ParamError, match=r"unknown study unit 'auto-ppo-hch'; allowed: auto-ist-hch, auto-pst-hch"):
        stage.main(["auto-ist-hch", "auto-ppo-hch"])
    subprocess.run(["git", "init", "-q"], check=True)
    (tmp_path / "proj" / "params.yaml").touch()  # untracked: differs from any commit
    with pytest.raises(ParamError, match=r"the training code differs from the commit .*params\.yaml.*commit it first"):
        stage.main(["auto-sac-hch"])
    with pytest.raises(ParamError, match=r"study\.threads must be an integer >= 1, got 0"):
        p = yaml.safe_load(Path("params.yaml").read_text())
        p["study"]["threads"] = 0
        Path("params.yaml").write_text(yaml.safe_dump(p))
        stage.main(["auto-sac-hch"])


def test_a_skill_unit_trains_on_the_studys_inputs_and_refuses_them_changed(tmp_path, monkeypatch):
    """Units read study/inputs, not data/: a rebuilt data/skills changes nothing; a changed study input is refused."""
    tmp = _project(tmp_path / "proj", monkeypatch)
    stage = _load("_study_unit4", ROOT / "stages" / "study_unit.py")
    trained = []
    monkeypatch.setattr(stage, "train_unit", lambda params, unit: trained.append(unit.name))
    (tmp / "data" / "skills" / "skills.pt").write_bytes(b"distilled on another CPU")  # data/: not what a unit reads
    stage.main(["auto-ist-hch"])
    from ist.runs import method_jobs
    from ist.study import plan

    up = plan.unit_params(stage.load(), plan.find_unit(stage.load(), "auto-ist-hch"))
    _, (job,) = method_jobs("ist", up, inputs_dir=tmp / "study" / "inputs")
    assert job.dirs == {"skills_dir": str(tmp / "study" / "inputs")}
    from ist import transfer

    want = transfer.source_state_bound(tmp / "data" / "collect" / "data.npz", up["transfer"]["input_clip"])
    assert (job.kwargs["inputs"].mean.tobytes(), job.kwargs["inputs"].std.tobytes()) == (
        want.mean.tobytes(), want.std.tobytes())  # the stored bound is the key states', bit for bit
    (tmp / "study" / "inputs" / "key_states_bound.json").write_text('{"mean": [0], "std": [1], "n_states": 1}')
    with pytest.raises(ParamError, match=r"^auto-pss-hca, auto-ist-hcu: the study's inputs are not what "
                                         r"study/inputs/inputs\.json records \(study/inputs/key_states_bound\.json "
                                         r"differs from inputs\.json's md5\); .*`git checkout -- study/inputs`"):
        stage.main(["auto-pss-hca", "auto-sac-hca", "auto-ist-hcu"])
    assert trained == ["auto-ist-hch"]  # refused before any unit trained
    stage.main(["auto-sac-hca"])  # sac reads neither the key states nor the skills
    assert trained == ["auto-ist-hch", "auto-sac-hca"]


def test_a_declared_unit_is_frozen_and_up_to_date_in_dvc(unit_run, monkeypatch):
    """dvc commit records the unit's lock; dvc status is then clean for it, and the default dvc.yaml never runs it."""
    import os

    tmp, stage, _ = unit_run
    monkeypatch.chdir(tmp)
    env = {**os.environ, "DVC_NO_ANALYTICS": "1"}

    def run(*cmd):
        out = subprocess.run(list(cmd), cwd=tmp, env=env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stdout + out.stderr
        return out.stdout

    run("git", "init", "-q")
    run("dvc", "init", "-q")
    stage.main([], declare=True)
    run("dvc", "commit", "-f", "study/dvc.yaml:auto-pst-hch")
    lock = yaml.safe_load((tmp / "study" / "dvc.lock").read_text())["stages"]["auto-pst-hch"]
    assert lock["params"]["params.yaml"]["study"] == STUDY  # the root params.yaml (wdir: ..)
    assert lock["outs"][0]["path"] == "study/runs/alpha-auto/pst/hch" and lock["outs"][0]["nfiles"] == 6 * 4 + 1
    from ist.study.inputs import dvc_dir_md5  # how study_rebuilt keys a build: DVC's own directory hash

    assert lock["outs"][0]["md5"] == dvc_dir_md5(tmp / "study" / "runs" / "alpha-auto" / "pst" / "hch")
    status = run("dvc", "status", "study/dvc.yaml:auto-pst-hch")
    assert "up to date" in status.lower() or status.strip() == "", status
    (tmp / "study" / "runs" / "alpha-auto" / "pst" / "hch" / LEVELS[0] / "seed0" / "eval.tsv").write_text("x\n")
    assert "modified" in run("dvc", "status", "study/dvc.yaml:auto-pst-hch")  # a changed output shows
    # dvc repro's default target, dvc.yaml, holds no study stage; the study's are found only below study/
    assert "auto-pst-hch" not in run("dvc", "stage", "list", "--name-only").split()
    assert "study/dvc.yaml:auto-pst-hch" in run("dvc", "stage", "list", "--name-only", "study/dvc.yaml").split()
