"""ist.study.train (`ist study train`): a study unit trains and writes exactly what the transfer stage would, level
by level, at the study's own params file, and a finished unit is committed data that no command retrains.

Tiny runs (eager SAC, 32-unit layers, 30-step episodes, one thread), in a tiny project at tmp_path.
"""

import copy
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import torch
import yaml

from ist import executor
from ist.params import ParamError
from ist.study import train as training
from ist.study.studies import FIRST
from tiny_project import link_project, write_study_inputs

ROOT = Path(__file__).resolve().parents[1]
PARAMS = yaml.safe_load((ROOT / "params.yaml").read_text())
STUDY_PARAMS = yaml.safe_load((ROOT / "study" / "params.yaml").read_text())
TINY = {"eval_episodes": 1, "max_steps": 30, "hidden_sizes": [32, 32], "batch_size": 16, "buffer_size": 400,
        "learning_starts": 20, "checkpoint_every": 1000}
STUDY = {"seeds": [0, 1], "episodes": 3, "arm_alpha": 0.5, "arm_levels": ["hch_d2.2_h0.3"], "threads": 1, "by_level": []}
LEVELS = ["hch_d2.2_h0.3", "hch_d3.2_h0.3", "hch_d3.2_h0.35"]
GIT_ENV = {"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t"}


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _project(tmp: Path, monkeypatch, study: dict | None = None, **transfer) -> Path:
    """A tiny project: ist and stages linked, params.yaml and study/params.yaml at tiny size, a random DIAYN policy
    and key states, and the study's inputs written from them."""
    link_project(tmp)
    for path, base in ((tmp / "params.yaml", PARAMS), (tmp / "study" / "params.yaml", STUDY_PARAMS)):
        p = copy.deepcopy(base)
        p.update(compile=False, device="cpu")
        p["transfer"].update(TINY, **transfer)
        if "study" in p:
            p["study"] = {**STUDY, **(study or {})}
        path.write_text(yaml.safe_dump(p, sort_keys=False))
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


def _run(cmd: list[str], cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", **GIT_ENV}
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    if check:
        assert out.returncode == 0, out.stdout + out.stderr
    return out


@pytest.fixture(scope="module")
def unit_run(tmp_path_factory):
    """auto-pst-hch trained once in a tiny project (2 seeds x 3 levels, 3 episodes a run)."""
    mp = pytest.MonkeyPatch()
    tmp = _project(tmp_path_factory.mktemp("unit") / "proj", mp)
    calls = []
    real = executor.run_shards
    mp.setattr(executor, "run_shards", lambda jobs, cfg: calls.append([j.runs for j in jobs]) or real(jobs, cfg))
    threads = torch.get_num_threads()
    training.train(FIRST, ["auto-pst-hch"], allow_uncommitted=True)
    assert torch.get_num_threads() == threads
    mp.undo()
    yield tmp, calls
    mp.undo()


def test_a_unit_trains_as_one_population_and_records_its_machine(unit_run):
    tmp, calls = unit_run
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
    tmp, _ = unit_run
    other = _project(tmp_path / "proj", monkeypatch, env="hch", methods=["pst"], seeds=[0, 1], episodes=3, shards=1,
                     threads=1)
    _load("_transfer_stage", ROOT / "stages" / "transfer.py").main("pst")
    unit = _files(tmp / "study" / "runs" / "alpha-auto" / "pst" / "hch")
    stage = _files(other / "data" / "transfer" / "pst")
    assert sorted(unit) == sorted(stage) and len(unit) == 6 * 4
    for name in unit:
        assert unit[name] == stage[name], name


def test_a_complete_unit_is_refused_and_a_missing_level_retrains_to_the_same_bytes(unit_run, monkeypatch, capsys):
    """A complete unit is never retrained (nor by the command: one error line, exit 2); with a level and the unit's
    summary gone, the population trains again and rewrites the level to the same bytes."""
    from ist import cli

    tmp, _ = unit_run
    monkeypatch.chdir(tmp)
    unit = tmp / "study" / "runs" / "alpha-auto" / "pst" / "hch"
    before = _files(unit)
    calls = []
    real = executor.run_shards
    monkeypatch.setattr(executor, "run_shards", lambda jobs, cfg: calls.append(jobs) or real(jobs, cfg))
    with pytest.raises(ParamError, match=r"^auto-pst-hch: complete \(alpha-auto/pst/hch/summary\.json in study/runs\): "
                                         r"a finished unit is committed data, never retrained$"):
        training.train(FIRST, ["auto-sac-hch", "auto-pst-hch"], allow_uncommitted=True)
    with pytest.raises(SystemExit) as e:
        cli.main(["study", "train", "auto-pst-hch"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: auto-pst-hch: complete") and err.count("\n") == 1
    assert calls == []  # refused before anything trained
    shutil.rmtree(unit / LEVELS[1])
    (unit / "summary.json").unlink()
    training.train(FIRST, ["auto-pst-hch"], allow_uncommitted=True)
    assert len(calls) == 1 and _files(unit) == before and (unit / "summary.json").exists()


def test_a_unit_by_level_writes_each_level_when_done_and_trains_one_level_alone(tmp_path, monkeypatch):
    """study.by_level: one population a level; an interrupted unit keeps its finished levels; --level trains one level
    alone (two levels side by side in two processes), and the last level written completes the unit."""
    tmp = _project(tmp_path / "proj", monkeypatch, study={"by_level": ["pst"]})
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
        training.train(FIRST, ["auto-pst-hch"], allow_uncommitted=True)
    assert [p.name for p in sorted(unit.iterdir())] == [LEVELS[0]] and not (unit / "summary.json").exists()
    calls.clear()
    monkeypatch.setattr(executor, "run_shards", lambda jobs, cfg: calls.append([j.runs for j in jobs]) or real(jobs, cfg))
    with pytest.raises(ParamError, match=rf"^auto-pst-hch {LEVELS[0]} is done \(study/runs/alpha-auto/pst/hch/"
                                         rf"{LEVELS[0]}\): a level in the study is committed data, never retrained$"):
        training.train(FIRST, ["auto-pst-hch"], level=LEVELS[0], allow_uncommitted=True)
    with pytest.raises(ParamError, match=r"^--level: auto-pst-hch has no level 'hch_d9'; allowed: hch_d2\.2_h0\.3, "):
        training.train(FIRST, ["auto-pst-hch"], level="hch_d9", allow_uncommitted=True)
    with pytest.raises(ParamError, match=r"^--level: name one unit \(a level is one unit's\), got auto-pst-hch, "):
        training.train(FIRST, ["auto-pst-hch", "auto-pss-hch"], level=LEVELS[1], allow_uncommitted=True)
    with pytest.raises(ParamError, match=r"^--level: auto-ist-hch trains its 3 levels as one population "
                                         r"\(study\.by_level does not list ist\)"):
        training.train(FIRST, ["auto-ist-hch"], level=LEVELS[1], allow_uncommitted=True)
    assert calls == []
    training.train(FIRST, ["auto-pst-hch"], level=LEVELS[2], allow_uncommitted=True)  # the third level alone
    assert [sorted({(f, g["h"], g["d"]) for f, g, _ in c[0]}) for c in calls] == [[("hch", 0.35, 3.2)]]
    assert [p.name for p in sorted(unit.iterdir())] == [LEVELS[0], LEVELS[2]] and not (unit / "summary.json").exists()
    calls.clear()
    training.train(FIRST, ["auto-pst-hch"], allow_uncommitted=True)  # resumes at the one level not yet written
    assert [sorted({(f, g["h"], g["d"]) for f, g, _ in c[0]}) for c in calls] == [[("hch", 0.3, 3.2)]]
    assert all(len(c) == 1 and len(c[0]) == 2 for c in calls)  # one population of 2 seeds a level
    summary = json.loads((unit / "summary.json").read_text())
    assert summary["transfer_params"]["shards"] == 3 and len(summary["runs"]) == 6
    walls = {r["level"]: r["wall_seconds"] for r in summary["runs"]}
    assert summary["wall_seconds"] == pytest.approx(sum(walls.values()), abs=0.2)  # three populations, each once
    other = _project(tmp_path / "other", monkeypatch, env="hch", methods=["pst"], seeds=[0, 1], episodes=3, shards=3,
                     threads=1)
    _load("_transfer_stage3", ROOT / "stages" / "transfer.py").main("pst")
    assert _files(unit) == _files(other / "data" / "transfer" / "pst")  # as the transfer stage at shards 3


def test_bad_unit_names_and_uncommitted_code_are_refused_before_training(tmp_path, monkeypatch):
    """Refused: an unknown unit, training code or study params that differ from HEAD, a bad study param. The default
    pipeline's params.yaml is not the study's: changing it is no reason to refuse."""
    tmp = _project(tmp_path / "proj", monkeypatch)
    trained = []
    monkeypatch.setattr(training, "train_unit", lambda params, unit, *a, **k: trained.append(unit.name))
    with pytest.raises(ParamError, match=r"unknown study unit 'auto-ppo-hch'; allowed: auto-ist-hch, auto-pst-hch"):
        training.train(FIRST, ["auto-ist-hch", "auto-ppo-hch"])
    with pytest.raises(ParamError, match=r"^name at least one study unit \(`ist study list` shows them\)$"):
        training.train(FIRST, [])
    _run(["git", "init", "-q"], tmp)
    _run(["git", "add", "-A"], tmp)
    _run(["git", "commit", "-qm", "tiny project"], tmp)
    with open(tmp / "params.yaml", "a") as f:
        f.write("# an experiment on the default pipeline\n")
    training.train(FIRST, ["auto-sac-hch"])
    assert trained == ["auto-sac-hch"]
    with open(tmp / "study" / "params.yaml", "a") as f:
        f.write("# a change to what every unit trains with\n")
    with pytest.raises(ParamError, match=r"^the training code differs from the commit a unit would record "
                                         r"\(study/params\.yaml\): commit it first$"):
        training.train(FIRST, ["auto-sac-hch"])
    (tmp / "study" / "inputs" / "extra.txt").write_text("untracked")
    with pytest.raises(ParamError, match=r"differs from the commit .*study/inputs/extra\.txt.*commit it first"):
        training.train(FIRST, ["auto-sac-hch"])
    p = yaml.safe_load((tmp / "study" / "params.yaml").read_text())
    p["study"]["threads"] = 0
    (tmp / "study" / "params.yaml").write_text(yaml.safe_dump(p))
    with pytest.raises(ParamError, match=r"study\.threads must be an integer >= 1, got 0"):
        training.train(FIRST, ["auto-sac-hch"])
    assert trained == ["auto-sac-hch"]


def test_a_skill_unit_trains_on_the_studys_inputs_and_refuses_them_changed(tmp_path, monkeypatch):
    """Units read study/inputs, not data/: a rebuilt data/skills or a retrained data/diayn changes nothing; a changed
    study input is refused."""
    from ist import transfer
    from ist.runs import method_jobs
    from ist.study import plan

    tmp = _project(tmp_path / "proj", monkeypatch)
    trained = []
    monkeypatch.setattr(training, "train_unit", lambda params, unit, *a, **k: trained.append(unit.name))
    (tmp / "data" / "skills" / "skills.pt").write_bytes(b"distilled on another CPU")  # data/: not what a unit reads
    training.train(FIRST, ["auto-ist-hch"])
    params = FIRST.load_params()
    up = plan.unit_params(params, plan.find_unit(params, "auto-ist-hch"))
    _, (job,) = method_jobs("ist", up, inputs_dir=tmp / "study" / "inputs")
    assert job.dirs == {"skills_dir": str(tmp / "study" / "inputs")}
    want = transfer.source_state_bound(tmp / "data" / "collect" / "data.npz", up["transfer"]["input_clip"])
    assert (job.kwargs["inputs"].mean.tobytes(), job.kwargs["inputs"].std.tobytes()) == (
        want.mean.tobytes(), want.std.tobytes())  # the stored bound is the key states', bit for bit
    pst = plan.unit_params(params, plan.find_unit(params, "auto-pst-hch"))
    _, (before,) = method_jobs("pst", pst, inputs_dir=tmp / "study" / "inputs")
    assert before.dirs == {"diayn_dir": str(tmp / "study" / "inputs" / "diayn")}  # the study's primitive skills
    assert (tmp / "study" / "inputs" / "diayn" / "policy.pt").read_bytes() == (
        tmp / "data" / "diayn" / "policy.pt").read_bytes()  # a copy, byte for byte
    (tmp / "data" / "diayn" / "policy.pt").write_bytes(b"retrained by dvc repro -f")
    _, (after,) = method_jobs("pst", pst, inputs_dir=tmp / "study" / "inputs")
    assert after.checkpoint == before.checkpoint and after.dirs == before.dirs  # data/diayn is not read
    copy_ = tmp / "study" / "inputs" / "diayn" / "policy.pt"
    kept = copy_.read_bytes()
    copy_.unlink()  # a missing study input names what writes it, not a DVC stage
    with pytest.raises(SystemExit, match=r"diayn/policy\.pt is missing: write it first \(`ist study inputs`\)$"):
        method_jobs("pst", pst, inputs_dir=tmp / "study" / "inputs")
    copy_.write_bytes(kept)
    (tmp / "study" / "inputs" / "key_states_bound.json").write_text('{"mean": [0], "std": [1], "n_states": 1}')
    with pytest.raises(ParamError, match=r"^auto-pss-hca, auto-ist-hcu: the study's inputs are not what "
                                         r"study/inputs/inputs\.json records \(study/inputs/key_states_bound\.json "
                                         r"differs from inputs\.json's md5\); .*`git checkout -- study/inputs`"):
        training.train(FIRST, ["auto-pss-hca", "auto-sac-hca", "auto-ist-hcu"])
    assert trained == ["auto-ist-hch"]  # refused before any unit trained
    training.train(FIRST, ["auto-sac-hca"])  # sac reads neither the key states nor the skills
    assert trained == ["auto-ist-hch", "auto-sac-hca"]
    write_study_inputs(tmp)  # the primitive skills' copy changed too: refused the same way
    (tmp / "study" / "inputs" / "diayn" / "policy.pt").write_bytes(b"other primitive skills")
    with pytest.raises(ParamError, match=r"^auto-pst-hch: .*study/inputs/diayn/policy\.pt differs from inputs\.json's"):
        training.train(FIRST, ["auto-pst-hch"])


def test_the_studys_stages_read_its_units_and_dvc_status_is_quiet(unit_run, tmp_path, monkeypatch):
    """study/dvc.yaml: no stage a unit; its stages depend on the committed runs, the study's params file and inputs.

    After `dvc repro study/dvc.yaml`, `dvc status` says up to date with no warning; a change to params.yaml (the
    default pipeline's) leaves the study up to date; a changed run shows; the default dvc.yaml holds no study stage.
    """
    from ist.distill import SkillNet, save_skill_net
    from ist.study.inputs import dvc_dir_md5

    tmp = _project(tmp_path / "proj", monkeypatch)
    shutil.copytree(unit_run[0] / "study" / "runs", tmp / "study" / "runs")
    torch.manual_seed(0)
    save_skill_net(tmp / "data" / "skills" / "skills.pt", SkillNet(17, 3, 6, [16]))  # skills_alone holds them
    write_study_inputs(tmp)
    # the untrained stages read both studies' inputs and play 17,100 episodes: tests/test_study_untrained.py
    # tests them on their own
    stages = yaml.safe_load((ROOT / "study" / "dvc.yaml").read_text())
    for name in ("untrained_rollouts", "untrained"):
        del stages["stages"][name]
    (tmp / "study" / "dvc.yaml").write_text(yaml.safe_dump(stages, sort_keys=False))
    _run(["git", "init", "-q"], tmp)
    _run(["dvc", "init", "-q"], tmp)
    _run(["dvc", "repro", "study/dvc.yaml"], tmp)
    status = _run(["dvc", "status"], tmp)  # every dvc.yaml of the repository; the default one has not run here
    assert "WARNING" not in status.stdout + status.stderr and "study/dvc.yaml" not in status.stdout
    status = _run(["dvc", "status", "study/dvc.yaml"], tmp)
    assert status.stdout.strip() == "Data and pipelines are up to date." and status.stderr == ""
    lock = yaml.safe_load((tmp / "study" / "dvc.lock").read_text())["stages"]
    assert sorted(lock) == ["level", "shared", "skills_alone", "tables"]
    assert lock["tables"]["params"] == {"study/params.yaml": {
        "study": STUDY, "envs": STUDY_PARAMS["envs"], "transfer.max_steps": 30, "transfer.eval_episodes": 1,
        "transfer.input_clip": 5.0, "transfer.skill_obs": "terrain"}}  # the study's own params file (wdir: ..)
    runs = next(d for d in lock["tables"]["deps"] if d["path"] == "study/runs")
    assert runs["md5"] == dvc_dir_md5(tmp / "study" / "runs") and runs["nfiles"] == 6 * 4 + 1
    assert not any(d["path"].startswith(("data/", "params.yaml")) for s in lock.values() for d in s["deps"])
    assert (tmp / "reports" / "study" / "table.md").exists() and (tmp / "reports" / "study" / "skills_alone.md").exists()
    shared = pd.read_csv(tmp / "reports" / "study" / "shared.csv")  # one row a committed run, each played
    assert len(shared) == 6 and set(shared["method"]) == {"pst"} and (shared["shared"] <= 1.0).all()
    p = yaml.safe_load((tmp / "params.yaml").read_text())  # an experiment on the default pipeline's params
    p["transfer"]["max_steps"], p["transfer"]["eval_episodes"] = 20, 3
    (tmp / "params.yaml").write_text(yaml.safe_dump(p))
    (tmp / "data" / "diayn" / "policy.pt").write_bytes(b"retrained")  # and on its outputs
    assert _run(["dvc", "status", "study/dvc.yaml"], tmp).stdout.strip() == "Data and pipelines are up to date."
    (tmp / "study" / "runs" / "alpha-auto" / "pst" / "hch" / LEVELS[0] / "seed0" / "eval.tsv").write_text("x\n")
    assert re.search(r"modified:\s+study/runs\n", _run(["dvc", "status", "study/dvc.yaml"], tmp).stdout)  # a changed run
    # dvc repro's default target, dvc.yaml, holds no study stage; the study's are found only below study/
    assert not [s for s in _run(["dvc", "stage", "list", "--name-only"], tmp).stdout.split() if "study" in s]
    assert sorted(_run(["dvc", "stage", "list", "--name-only", "study/dvc.yaml"], tmp).stdout.split()) == [
        "study/dvc.yaml:level", "study/dvc.yaml:shared", "study/dvc.yaml:skills_alone", "study/dvc.yaml:tables"]


def test_ist_study_inputs_writes_the_skills_primitive_skills_and_bound_once(tmp_path, monkeypatch):
    from ist.study import inputs
    from ist.study.inputs import dvc_dir_md5, md5

    tmp = _project(tmp_path / "proj", monkeypatch)
    with pytest.raises(ParamError, match=r"^study/inputs exists and every skill level trained on it: --force"):
        inputs.command(FIRST)
    (tmp / "data" / "skills" / "skills.pt").write_bytes(b"another build")
    inputs.command(FIRST, force=True)
    rec = json.loads((tmp / "study" / "inputs" / "inputs.json").read_text())
    assert sorted(rec["md5"]) == ["diayn/policy.pt", "key_states_bound.json", "skills.pt"]
    assert rec["md5"]["diayn/policy.pt"] == md5(tmp / "data" / "diayn" / "policy.pt")  # a copy, byte for byte
    assert rec["source"] == {p: dvc_dir_md5(tmp / p) for p in ("data/skills", "data/collect", "data/diayn")}
    assert inputs.problems(FIRST.inputs) == [] and inputs.matches_source(FIRST.inputs)
    shutil.rmtree(tmp / "data" / "diayn")
    shutil.rmtree(tmp / "study" / "inputs")
    with pytest.raises(SystemExit, match=r"data/diayn/policy\.pt is missing: run the upstream stage first "
                                         r"\(`dvc repro pretrain_diayn`\)"):
        inputs.command(FIRST)


def test_the_authors_study_plans_its_five_methods_on_nine_levels_and_the_papers_budget():
    from ist.study import plan
    from ist.study.studies import STUDIES

    st = STUDIES["authors"]
    params = st.load_params()
    assert params["transfer"]["skill_obs"] == "world" and params["study"]["reuse"] == {"sac": "first"}
    us = plan.units(params)
    grid = [u for u in us if not u.budget and not u.layout]
    assert [u.name for u in grid[:5]] == ["auto-ist_published-hch", "auto-bias-hch", "auto-pst-hch", "auto-pss-hch",
                                          "auto-ist-hch"]
    assert len(grid) == 15 and {u.method for u in grid} == {"ist_published", "bias", "pst", "pss", "ist"}
    assert all(u.episodes == 150 and u.seeds == (0, 1, 2) and u.alpha == "auto" for u in grid)
    assert {u.method: u.shards for u in grid if u.family == "hcu"} == {"ist_published": 1, "bias": 1, "pst": 3,
                                                                         "pss": 3, "ist": 3}
    budgets = [u for u in us if u.budget]
    assert [u.name for u in budgets] == ["1000ep-auto-ist_published-hcu", "1000ep-auto-bias-hch",
                                         "1000ep-auto-ist_published-hch", "1000ep-auto-pst-hch",
                                         "1000ep-auto-pss-hch", "1000ep-auto-sac-hch"]
    assert all(u.episodes == 1000 and u.members == 3 and u.shards == 1 for u in budgets)
    assert all([lv.name for lv in u.levels] == ["hch_d2.2_h0.3"] for u in budgets[1:])
    assert budgets[-1].path == "episodes-1000/alpha-auto/sac/hch" and budgets[-1].max_steps == 500
    assert budgets[4].max_steps == 1000  # PSS keeps its 1,000-step cap at the paper's budget
    budget = budgets[0]
    assert budget.path == "episodes-1000/alpha-auto/ist_published/hcu" and [lv.name for lv in budget.levels] == ["hcu_h0.3"]
    up = plan.unit_params(params, budget)
    assert up["transfer"]["episodes"] == 1000 and up["transfer"]["methods"] == ["ist_published"]
    assert up["transfer"]["max_steps"]["ist_published"] == 500
    assert plan.unit_params(params, budgets[-1])["transfer"]["methods"] == ["sac"]
    # the first study's grid is what it was; its budget adds IST and PSS on our skills at the paper's budget
    first = STUDIES["first"].load_params()
    assert first["study"]["methods"] == ["ist", "pst", "pss", "sac"]
    assert [u.name for u in plan.units(first) if u.budget] == ["1000ep-auto-ist-hch", "1000ep-auto-pss-hch"]
    assert len([u for u in plan.units(first) if not u.budget]) == 16


def test_the_authors_study_plans_the_slab_beside_the_ramp():
    """study.slab: ist_published and bias on HCA u=8 and 13.76 laid out as the authors' slab, in their own
    directory, one population each, trained on envs that are the slab (not the ramp of the same u)."""
    from ist import envs
    from ist.params import STUDY_SCHEMA, validate
    from ist.study import plan
    from ist.study.studies import STUDIES

    params = STUDIES["authors"].load_params()
    slab = [u for u in plan.units(params) if u.layout]
    assert [u.name for u in slab] == ["slab-auto-ist_published-hca", "slab-auto-bias-hca"]
    u = slab[0]
    assert u.path == "alpha-auto/ist_published/hca-slab" and u.members == 6 and u.shards == 1 and u.episodes == 150
    assert [lv.name for lv in u.levels] == ["hca_u8_slab", "hca_u13.76_slab"]
    up = plan.unit_params(params, u)
    assert up["envs"]["hca"]["levels"] == [{"u": 8.0, "layout": "slab"}, {"u": 13.76, "layout": "slab"}]
    env = envs.make("hca", **up["envs"]["hca"]["levels"][0], max_steps=10)
    try:
        assert env.unwrapped.layout == "slab"
    finally:
        env.close()
    grid = {x.path for x in plan.units(params) if not x.layout}
    assert not {x.path for x in slab} & grid  # never in a grid unit's directory
    bad = {**params, "study": {**params["study"], "slab": {"methods": ["bias"], "levels": ["hch_d2.2_h0.3"]}}}
    with pytest.raises(ParamError, match=r"study\.slab\.levels must name ramp levels of hca"):
        validate(bad, STUDY_SCHEMA)


def test_ist_study_inputs_of_a_walker2d_study_reads_its_skills_and_refuses_the_cheetahs_key_states(tmp_path,
                                                                                                  monkeypatch):
    """A study whose params say body: walker2d copies data/diayn_walker2d and refuses key states of the cheetah."""
    import numpy as np
    import yaml

    from ist.bodies import BodyMismatch
    from ist.study import inputs
    from ist.study.inputs import md5
    from ist.study.studies import Study
    from tiny_project import save_tiny_diayn

    tmp = _project(tmp_path / "proj", monkeypatch)
    walker = Study.at("walker", "study/walker", "reports/study/walker")
    (tmp / "study" / "walker").mkdir(parents=True)
    params = yaml.safe_load((tmp / "study" / "params.yaml").read_text())
    (tmp / walker.params).write_text(yaml.safe_dump({**params, "body": "walker2d"}, sort_keys=False))
    with pytest.raises(SystemExit, match=r"data/diayn_walker2d/policy\.pt is missing: run the upstream stage first "
                                         r"\(`dvc repro pretrain_diayn_walker2d`\)"):
        inputs.command(walker)
    save_tiny_diayn(tmp / "data" / "diayn_walker2d")
    with pytest.raises(BodyMismatch, match=r"data/collect/data\.npz \(study walker\) was made on body halfcheetah, "
                                           r"not walker2d"):
        inputs.command(walker)
    with np.load(tmp / "data" / "collect" / "data.npz") as z:
        arrays = dict(z)
    np.savez(tmp / "data" / "collect" / "data.npz", **arrays, body=np.array("walker2d"))
    inputs.command(walker)
    rec = json.loads((tmp / walker.inputs / "inputs.json").read_text())
    assert rec["body"] == "walker2d" and "data/diayn_walker2d" in rec["source"]
    assert rec["md5"]["diayn/policy.pt"] == md5(tmp / "data" / "diayn_walker2d" / "policy.pt")


def test_a_walker2d_unit_trains_to_its_step_budget_and_records_the_body(tmp_path, monkeypatch):
    """The Walker2d study's layout at tiny size: one family, a step budget (study.steps) that ends every run before
    its episodes do; each run records body walker2d, took exactly the budget's steps and counts the episodes it
    finished (the walker falls within a few dozen steps at first)."""
    from ist.study.studies import Study

    tmp = _project(tmp_path / "proj", monkeypatch)
    walker = Study.at("walker", "study/walker", "reports/study/walker")
    (tmp / "study" / "walker").mkdir(parents=True)
    params = yaml.safe_load((ROOT / "study" / "walker2d" / "params.yaml").read_text())
    params.update(compile=False, device="cpu")
    params["transfer"].update(TINY, max_steps=200)
    params["study"].update(seeds=[0, 1], episodes=1000, steps=150, by_level=[])
    (tmp / walker.params).write_text(yaml.safe_dump(params, sort_keys=False))
    assert not (tmp / walker.inputs).exists()  # sac and bias read no skills: they train before the inputs exist
    training.train(walker, ["auto-sac-hch", "auto-bias-hch"], allow_uncommitted=True)
    with pytest.raises(ParamError, match=r"^auto-ist-hch: the study.s inputs are not what study/walker/inputs"):
        training.train(walker, ["auto-ist-hch"], allow_uncommitted=True)
    assert (tmp / walker.runs / "alpha-auto" / "bias" / "hch" / "summary.json").exists()
    unit = tmp / walker.runs / "alpha-auto" / "sac" / "hch"
    summary = json.loads((unit / "summary.json").read_text())
    assert summary["transfer_params"]["steps"] == 150 and len(summary["runs"]) == 4  # 2 levels x 2 seeds
    for run in summary["runs"]:
        assert run["body"] == "walker2d" and run["steps"] == 150
        lines = (unit / run["level"] / f"seed{run['seed']}" / "episodes.tsv").read_text().splitlines()[1:]
        lengths = [int(line.split("\t")[3]) for line in lines]
        assert 3 <= len(lengths) < 1000 and sum(lengths) <= 150  # finished episodes only, none past the budget
