"""ist.study.flat: when SAC walks on flat ground, read off hand-made logs; a tiny real run on Walker2d."""

import copy
from pathlib import Path

import pytest
import yaml

from ist.params import ParamError, validate
from ist.study import flat

ROOT = Path(__file__).resolve().parents[1]


def _row(step, length, velocity):
    return {"step": step, "length": length, "velocity": velocity}


def test_walking_step_is_the_first_window_where_half_the_episodes_walk():
    falls = [_row(100 * (i + 1), 100, 1.0) for i in range(10)]  # fast, but too short: none walks
    walking = [_row(1000 + 300 * (i + 1), 300, 0.6) for i in range(5)]
    slow = [_row(2500 + 300 * (i + 1), 300, 0.4) for i in range(5)]  # long, but below 0.5 m/s
    assert flat.walking_step(falls) is None
    assert flat.walking_step(falls + walking) == walking[-1]["step"]  # the 5th walking episode makes 5 of 10
    assert flat.walking_step(falls + walking[:4] + slow) is None
    assert flat.walking_step(falls + walking[:4] + slow, share=0.4) == walking[-1]["step"] - 300
    assert flat.walks(_row(0, 250, 0.5)) and not flat.walks(_row(0, 249, 2.0))


def test_episode_rows_read_distance_and_velocity_off_the_log():
    log = [{"step": 200, "return": 5.0, "length": 200, "x_position": 0.8},
           {"step": 1200, "return": 900.0, "length": 1000, "x_position": 8.0}]
    rows = flat.episode_rows(log, dt=0.008)
    assert [r["step"] for r in rows] == [200, 1200]
    assert rows[0]["velocity"] == pytest.approx(0.8 / 1.6) and rows[1]["velocity"] == pytest.approx(1.0)


def _tiny_params(body="walker2d"):
    p = copy.deepcopy(yaml.safe_load((ROOT / "params.yaml").read_text()))
    p["body"], p["compile"], p["device"] = body, False, "cpu"
    p["transfer"].update(hidden_sizes=[16], batch_size=16, buffer_size=500, learning_starts=50, max_steps=200,
                         checkpoint_every=100)
    return validate(p)


def test_an_untrained_walker_falls_and_never_walks_nor_passes_a_hurdle(tmp_path):
    agent, rows = flat.train_flat(_tiny_params(), seed=0, steps=300, progress=None, checkpoint=False)
    assert rows and rows[-1]["step"] <= 300 and all(r["length"] < flat.WALK_STEPS for r in rows)  # it falls
    assert flat.walking_step(rows) is None
    rates = flat.hurdle_rates(agent, "walker2d", 2.2, [0.0, 0.1, 0.3], episodes=2, seed=0, max_steps=200)
    assert [(r["h"], r["actions"], r["episodes"]) for r in rates] == [
        (h, kind, 2) for h in (0.0, 0.1, 0.3) for kind in ("deterministic", "sampled")]
    assert all(r["success_rate"] == 0.0 for r in rates)  # 300 steps of SAC cannot walk 2.2 m, even on flat ground
    # flat ground's rule on the same policy: a finish line behind the start is reached standing at once
    (behind,) = flat.hurdle_rates(agent, "walker2d", -1.0, [0.0], episodes=2, seed=0, max_steps=200,
                                  actions=["sampled"])
    assert behind["success_rate"] == 1.0
    with pytest.raises(ValueError, match="actions must be among deterministic, sampled"):
        flat.hurdle_rates(agent, "walker2d", 2.2, [0.0], episodes=1, seed=0, max_steps=200, actions=["mean"])


def test_flat_ground_success_is_reaching_the_line_standing():
    assert flat.reached([0.5, 1.5, 2.3], fell=False, d=2.2)
    assert not flat.reached([0.5, 1.5, 2.1], fell=False, d=2.2)
    assert not flat.reached([0.5, 1.5, 2.3], fell=True, d=2.2)  # it crossed the line falling: the hurdle env's rule
    assert flat.reached([0.5, 2.25, 2.3], fell=True, d=2.2)  # standing when it crossed, then fell


def test_flat_refuses_a_body_that_never_falls(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(_tiny_params("halfcheetah"), sort_keys=False))
    with pytest.raises(ParamError, match="body: halfcheetah never ends an episode"):
        flat.command(path, tmp_path / "flat", [0], 10, 2.2, [0.1], 1)


def test_the_command_writes_each_seed_and_the_hurdles_and_keeps_a_finished_seed(tmp_path, monkeypatch):
    import csv
    import json

    monkeypatch.chdir(tmp_path)  # the checkpoint lives in the work tree's data/.checkpoints
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(_tiny_params(), sort_keys=False))
    rows = flat.command(path, tmp_path / "flat", [0, 1], 120, 2.2, [0.1, 0.2], 1)
    assert [(r["seed"], r["h"], r["actions"]) for r in rows] == [
        (seed, h, kind) for seed in (0, 1) for h in (0.1, 0.2) for kind in ("deterministic", "sampled")]
    with open(tmp_path / "flat" / "hurdles.csv") as f:
        assert [r["success_rate"] for r in csv.DictReader(f)] == ["0"] * 8
    summary = json.loads((tmp_path / "flat" / "seed1" / "summary.json").read_text())
    assert summary["body"] == "walker2d" and summary["steps"] == 120 and summary["walking_step"] is None
    before = (tmp_path / "flat" / "seed0" / "policy.pt").read_bytes()
    flat.command(path, tmp_path / "flat", [0], 120, 2.2, [0.1], 1)  # a finished seed is read, not retrained
    assert (tmp_path / "flat" / "seed0" / "policy.pt").read_bytes() == before
    assert not list((tmp_path / "data" / ".checkpoints").glob("flat-*.pt"))  # removed once written


def test_the_default_out_is_flat_beside_a_studys_params_and_never_a_flat_inside_flat():
    assert flat.default_out("study/walker2d/params.yaml") == Path("study/walker2d/flat")
    assert flat.default_out("study/walker2d/flat/params.yaml") == Path("study/walker2d/flat")  # rerun in place
