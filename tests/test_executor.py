"""ist.executor: shards of a method's runs, run here or on Ray, give the same outputs; Ray runs resume.

The Ray tests share one local Ray (2 CPUs, a 100 MB object store), started once for the module.
Every run is tiny (eager SAC, 32-unit layers, episodes of 30-50 steps, one torch thread unless a test says).
"""

import copy
import importlib.util
import json
import os
import signal
from pathlib import Path

import pytest
import torch
import yaml

from ist import executor
from ist.executor import ExecutorConfig, ShardJob, run_shards, shard_jobs, split
from ist.params import ParamError, validate
from tiny_project import link_project

ROOT = Path(__file__).resolve().parents[1]
PARAMS = yaml.safe_load((ROOT / "params.yaml").read_text())
TP = {"env": "hch", "seeds": [0], "episodes": 3, "eval_episodes": 1, "max_steps": 30, "hidden_sizes": [32, 32],
      "lr": 1e-3, "gamma": 0.99, "tau": 0.02, "batch_size": 16, "buffer_size": 400, "learning_starts": 20,
      "alpha": "auto", "checkpoint_every": 1000, "dtype": "float32", "skill_obs": "terrain", "input_clip": 5.0,
      "shards": 2, "threads": 1}
LEVELS = [("hch", {"d": 2.2, "h": 0.3}), ("hch", {"d": 3.2, "h": 0.3}), ("hch", {"d": 3.2, "h": 0.35})]
PLAN = [(f, g, 0) for f, g in LEVELS]
LOCAL1 = ExecutorConfig(kind="local")
RAY1 = ExecutorConfig(kind="ray", checkpoint_seconds=0)


@pytest.fixture(scope="module")
def ray_cluster():
    """One local Ray for the module, started as the executor starts one (and its Ctrl-C handler kept)."""
    pytest.importorskip("ray")
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    cfg = ExecutorConfig(kind="ray", object_store_memory=100 * 1024 * 1024)
    with executor.ray_session(cfg) as ray:
        assert ray.cluster_resources()["CPU"] == os.cpu_count()
        assert {s: signal.getsignal(s) for s in before} == before  # ray.init's own handlers were undone
        assert ray.get(ray.remote(lambda: os.nice(0)).remote()) == os.nice(0)  # conftest: not starved beside units
        yield ray
    assert not ray.is_initialized()  # a local Ray the executor started is shut down after


def _jobs(tp: dict, plan=PLAN, checkpoint=lambda runs: None, method: str = "sac") -> list[ShardJob]:
    return shard_jobs(method, plan, tp, kwargs={"device": "cpu", "compile": False}, checkpoint=checkpoint)


def _episodes(rows: list[dict]) -> str:
    """The runs' episode logs and weights, serialised: equal strings mean equal runs, bit for bit."""
    return json.dumps([{"episodes": r["episodes"], "eval": r["eval"],
                        "actor": {k: v.double().flatten().tolist() for k, v in r["policy"]["actor"].items()}}
                       for r in rows], sort_keys=True)


# ----------------------------------------------------------------------------- shards (no Ray)


def test_split_is_contiguous_and_as_even_as_possible():
    assert split(list(range(5)), 2) == [[0, 1, 2], [3, 4]]
    assert split(list(range(27)), 4) == [list(range(0, 7)), list(range(7, 14)), list(range(14, 21)),
                                         list(range(21, 27))]
    assert split([1, 2, 3], 1) == [[1, 2, 3]] and split([1, 2, 3], 3) == [[1], [2], [3]]
    assert executor.merge(split(list(range(10)), 3)) == list(range(10))
    with pytest.raises(ParamError, match=r"transfer\.shards must be an integer in \[1, 3\]"):
        split([1, 2, 3], 4)


def test_one_shard_is_todays_population_and_two_shards_its_runs_in_plan_order(one_thread):  # TP: 1 thread
    from ist.transfer import policy_state, run_population

    whole = run_population("sac", PLAN, TP, device="cpu", compile=False)
    for r in whole:
        r["policy"] = policy_state(r.pop("agent"))
    one = run_shards(_jobs({**TP, "shards": 1}), LOCAL1)
    assert len(one) == 1 and _episodes(one[0]) == _episodes(whole)  # shards=1: the stage as it was
    two = run_shards(_jobs(TP), LOCAL1)
    assert [len(s) for s in two] == [2, 1]
    for part, runs in zip(two, split(PLAN, 2), strict=True):  # each shard is the population of its own runs
        alone = run_population("sac", runs, TP, device="cpu", compile=False)
        assert [r["episodes"] for r in part] == [r["episodes"] for r in alone]
        assert all(r["members"] == len(runs) for r in part)
    merged = executor.merge(two)
    assert [r["run_seed"] for r in merged] == [r["run_seed"] for r in whole]  # the union, in plan order


# ----------------------------------------------------------------------------- params


def _with(**groups) -> dict:
    p = copy.deepcopy(PARAMS)
    for group, values in groups.items():
        p[group].update(values)
    return p


@pytest.mark.parametrize("group,values,message", [
    ("executor", {"kind": "dask"}, r"^executor\.kind must be one of local, ray; got 'dask'$"),
    ("executor", {"address": "head"}, r"^executor\.address must be null \(start a local Ray\), auto .* or HOST:PORT"),
    ("executor", {"address": "head:99999"}, r"^executor\.address must be null"),
    ("executor", {"num_cpus": 0}, r"^executor\.num_cpus must be 'auto' or an integer >= 1"),
    ("executor", {"object_store_memory": 1000}, r"^executor\.object_store_memory must be null .* >= 78643200"),
    ("executor", {"retries": -1}, r"^executor\.retries must be an integer >= 0, got -1$"),
    ("executor", {"checkpoint_seconds": "often"}, r"^executor\.checkpoint_seconds must be a finite number"),
    ("executor", {"nodes": 3}, r"^executor\.nodes is not a known key; allowed under executor: kind, address"),
    ("transfer", {"shards": 0}, r"^transfer\.shards must be an integer >= 1, got 0$"),
    ("transfer", {"threads": 0}, r"^transfer\.threads must be an integer >= 1, got 0$"),
    ("transfer", {"threads": 1.5}, r"^transfer\.threads must be an integer >= 1, got 1\.5$"),
    ("transfer", {"threads": "auto"}, r"^transfer\.threads must be an integer >= 1, got 'auto'$"),
    ("transfer", {"threads": True}, r"^transfer\.threads must be an integer >= 1, got True$"),
    ("transfer", {"shards": 4}, r"^transfer\.shards must be an integer in \[1, 3\] \(transfer\.env=hch: 3 levels x "
                                r"1 seeds = 3 runs a method, at least one run a shard\), got 4$"),
])
def test_bad_executor_and_shards_params_name_the_key(group, values, message):
    with pytest.raises(ParamError, match=message) as e:
        validate(_with(**{group: values}))
    assert "\n" not in str(e.value)


def test_executor_params_defaults_and_good_values():
    p = validate(PARAMS)
    assert p["transfer"]["shards"] == 1 and p["transfer"]["threads"] == 2
    assert p["executor"] == {"kind": "local", "address": None, "num_cpus": "auto", "object_store_memory": None,
                             "retries": 2, "checkpoint_seconds": 60.0}
    for address in ("auto", "10.0.0.1:6379", "head-node:6379"):
        assert validate(_with(executor={"kind": "ray", "address": address}))["executor"]["address"] == address
    assert validate(_with(transfer={"env": "all", "seeds": [0, 1, 2], "shards": 27}))["transfer"]["shards"] == 27
    missing = copy.deepcopy(PARAMS)
    del missing["executor"]
    with pytest.raises(ParamError, match="params.yaml is missing executor"):
        validate(missing)


def test_executor_is_not_a_stage_param_but_its_module_is_a_transfer_dep():
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    assert all("executor" not in str(s.get("params", [])) for s in stages.values())
    assert "ist/executor.py" in stages["transfer"]["deps"]


def test_task_cpus_auto_reserves_the_shards_threads():
    assert executor.task_cpus(ExecutorConfig(kind="ray"), 2) == 2
    assert executor.task_cpus(ExecutorConfig(kind="ray"), 1) == 1
    assert executor.task_cpus(ExecutorConfig(kind="ray", num_cpus=3), 1) == 3  # a reservation, never the threads


def test_run_shard_trains_with_transfer_threads_whatever_the_caller_set(monkeypatch):
    from ist import transfer

    seen = []
    monkeypatch.setattr(transfer, "run_population", lambda *a, **kw: seen.append(torch.get_num_threads()) or [])
    before = torch.get_num_threads()
    for threads in (1, 2):
        executor.run_shard(ShardJob("sac", PLAN[:1], {**TP, "threads": threads}))
    assert seen == [1, 2] and torch.get_num_threads() == before


def test_pack_and_unpack_dirs_round_trip(tmp_path):
    (tmp_path / "a" / "sub").mkdir(parents=True)
    (tmp_path / "a" / "x.pt").write_bytes(b"\x00\x01")
    (tmp_path / "a" / "sub" / "y.txt").write_bytes(b"y")
    packed = executor.pack_dirs({"skills_dir": str(tmp_path / "a"), "diayn_dir": str(tmp_path / "missing")})
    assert packed == {"skills_dir": {"sub/y.txt": b"y", "x.pt": b"\x00\x01"}, "diayn_dir": {}}
    dirs = executor.unpack_dirs(packed, tmp_path / "out")
    assert (Path(dirs["skills_dir"]) / "sub" / "y.txt").read_bytes() == b"y"
    with pytest.raises(ValueError, match="outside"):
        executor.unpack_dirs({"k": {"../evil": b""}}, tmp_path / "out2")


# ----------------------------------------------------------------------------- Ray


def _stage(tmp_path: Path, monkeypatch, method: str, executor_params: dict, transfer_params: dict) -> Path:
    """Run stages/transfer.py's main for ``method`` in a tiny project at ``tmp_path`` (params.yaml's executor group
    and transfer.threads, unless given); returns its output dir."""
    link_project(tmp_path)
    params = copy.deepcopy(PARAMS)
    params.update(compile=False, device="cpu")
    params["transfer"].update({k: v for k, v in TP.items() if k in params["transfer"] and k != "threads"},
                              methods=[method], **transfer_params)
    params["executor"].update(executor_params)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    monkeypatch.chdir(tmp_path)
    spec = importlib.util.spec_from_file_location("_transfer_stage", ROOT / "stages" / "transfer.py")
    stage = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(stage)
    stage.main(method)
    assert not list((tmp_path / "data" / ".checkpoints").glob("*"))  # every shard's checkpoint removed
    out = tmp_path / "data" / "transfer" / method
    return out.rename(tmp_path / f"{method}-{executor_params['kind']}")


def _files(out: Path) -> dict[str, bytes]:
    files = {}
    for p in sorted(out.rglob("*")):
        if p.is_file():
            data = p.read_bytes()
            if p.name == "summary.json":  # the one field that is a timing
                data = json.dumps(_drop_timing(json.loads(data)), sort_keys=True).encode()
            files[p.relative_to(out).as_posix()] = data
    return files


def _drop_timing(d):
    if isinstance(d, dict):
        return {k: _drop_timing(v) for k, v in d.items() if k != "updates_per_s"}
    return [_drop_timing(v) for v in d] if isinstance(d, list) else d


@pytest.mark.parametrize("method,threads", [("sac", None), ("pst", None), ("pst", 1)])
def test_the_stage_writes_the_same_files_on_ray_as_locally(method, threads, ray_cluster, tmp_path, monkeypatch):
    """Two shards, at the default executor params and ``transfer.threads`` (2; and 1): the local shards run in
    this process one after another, the Ray shards as tasks. episodes.tsv, eval.tsv, policy.pt equal byte for byte."""
    tp = {} if threads is None else {"threads": threads}
    local = _files(_stage(tmp_path, monkeypatch, method, {"kind": "local"}, tp))
    on_ray = _files(_stage(tmp_path, monkeypatch, method, {"kind": "ray"}, tp))
    assert sorted(local) == sorted(on_ray) and len(local) == 3 * 4 + 1
    for name in local:
        assert local[name] == on_ray[name], name
    summary = json.loads(local["summary.json"])
    assert [r["members"] for r in summary["runs"]] == [2, 2, 1]  # shards=2 of 3 runs


RESUME_TP = {**TP, "episodes": 6, "max_steps": 30, "checkpoint_every": 30}  # a checkpoint at every episode end
RESUME_PLAN = PLAN[:2]  # two shards of one run


@pytest.fixture(scope="module")
def unbroken(ray_cluster):
    """The resume tests' shards run without a break, on Ray."""
    return [_episodes(s) for s in run_shards(_jobs(RESUME_TP, RESUME_PLAN), RAY1)]


def test_ray_resumes_every_shard_after_ctrl_c(unbroken, tmp_path, one_thread):
    """Ctrl-C once a checkpoint came back; the rerun resumes from the stored checkpoints and ends as an unbroken run."""
    from ist.io import load_torch

    tp = RESUME_TP

    def checkpoint(runs):
        return tmp_path / f"shard-{runs[0][1]['d']}-{runs[0][1]['h']}.pt"

    jobs = _jobs(tp, RESUME_PLAN, checkpoint=checkpoint)
    stored = []

    def ctrl_c(i, path):
        stored.append((i, load_torch(path)))
        os.kill(os.getpid(), signal.SIGINT)  # as a terminal's Ctrl-C: the default handler must still raise

    # Python's own Ctrl-C handler, as in a terminal: a process started in the background by a
    # non-interactive shell inherits SIGINT ignored, and Python then leaves it so
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            run_shards(jobs, RAY1, on_checkpoint=ctrl_c)
    finally:
        signal.signal(signal.SIGINT, before)
    assert len(stored) == 1
    i, ck = stored[0]
    assert jobs[i].checkpoint.exists()
    done = [len(m["episodes"]) for m in ck["members"] if m is not None]
    assert done and min(done) < tp["episodes"], "the checkpoint came back only once the shard had finished"
    log = []
    resumed = run_shards(jobs, RAY1, log=log.append)
    assert any("resuming from its checkpoint" in line for line in log)
    assert [_episodes(s) for s in resumed] == unbroken


def test_ray_resubmits_a_lost_shard_from_its_last_checkpoint(unbroken, tmp_path, one_thread):
    """A task whose worker dies (as on a lost node) runs again from the checkpoint the driver stored."""
    import re

    jobs = _jobs(RESUME_TP, RESUME_PLAN, checkpoint=lambda runs: tmp_path / f"shard-{runs[0][1]['d']}.pt")
    log, killed = [], []

    def kill_worker(i, path):
        if not killed:
            pids = dict(re.findall(r"shard (\d+)/\d+ started on .* pid (\d+)", "\n".join(log)))
            os.kill(int(pids[str(i + 1)]), signal.SIGKILL)
            killed.append(i)

    resumed = run_shards(jobs, RAY1, on_checkpoint=kill_worker, log=log.append)
    assert killed and any(f"shard {killed[0] + 1}/2 was lost" in line for line in log), log
    assert any(f"shard {killed[0] + 1}/2 on Ray (1 CPU, 1 torch threads), resuming from its checkpoint" in line for line in log), log
    assert [_episodes(s) for s in resumed] == unbroken


def test_ray_gives_a_training_error_back_as_itself(ray_cluster):
    bad = [ShardJob("ppo", PLAN[:1], TP, kwargs={"device": "cpu", "compile": False})]
    with pytest.raises(ValueError, match="unknown method 'ppo'"):
        run_shards(bad, RAY1)


def test_ray_executor_without_ray_is_a_param_error(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_ray(name, *args, **kw):
        if name == "ray":
            raise ImportError("no ray")
        return real_import(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(ParamError, match=r"executor\.kind: ray needs the ray package"):
        run_shards(_jobs(TP), ExecutorConfig(kind="ray"))


def test_torch_threads_sets_and_restores_the_threads():
    n = torch.get_num_threads()
    with executor.torch_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == n


def test_ray_refuses_more_threads_than_a_node_has(ray_cluster):
    with pytest.raises(ParamError, match=r"needs 3 CPUs \(executor\.num_cpus: auto, transfer\.threads: 3\), but the "
                                         r"largest node has 2: lower transfer\.threads"):
        run_shards(_jobs({**TP, "threads": 3}), RAY1)
