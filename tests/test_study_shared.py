"""ist.study.shared: the share of a final policy's control in one action on every joint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ist.study.shared import shared_markdown, shared_share

ROOT = Path(__file__).resolve().parents[1]


def test_the_share_is_one_for_a_shared_action_zero_for_opposed_joints_and_about_one_over_n_apart():
    steps = np.linspace(-1, 1, 50)
    assert shared_share(np.repeat(steps[:, None], 6, axis=1)) == pytest.approx(1.0)
    assert shared_share(np.array([[0.5, -0.5], [-1.0, 1.0]])) == pytest.approx(0.0)
    assert shared_share(np.array([[1.0, 0.0]])) == pytest.approx(0.5)  # n (1/2)^2 / 1
    apart = np.random.default_rng(0).normal(size=(20_000, 6))
    assert shared_share(apart) == pytest.approx(1 / 6, abs=0.01)
    assert np.isnan(shared_share(np.zeros((3, 6))))
    with pytest.raises(ValueError, match="steps, joints"):
        shared_share(np.zeros((0, 6)))


def _run(tmp_path: Path, method: str, body: str, params: dict, inputs: Path):
    """A run directory holding an untrained final policy of ``method`` on HCH d=2.2 h=0.1 (seed 0)."""
    from ist import transfer
    from ist.sac import SAC, SACConfig
    from ist.study.inputs import bound
    from ist.study.load import Run

    geometry = {"d": 2.2, "h": 0.1}
    env = transfer.make_method_env(method, "hch", geometry, 60, inputs=bound(inputs, 5.0), skills_dir=inputs,
                                   diayn_dir=inputs / "diayn", body=body)
    agent = SAC(env.observation_space.shape[0], env.action_space.shape[0],
                SACConfig(hidden_sizes=(16,), buffer_size=1, compile=False, device="cpu"), seed=3)
    env.close()
    path = tmp_path / method / "seed0"
    path.mkdir(parents=True)
    transfer.save_policy(path / "policy.pt", agent, method, "hch", geometry, 60, body=body)
    return Run("auto", method, "hch", "hch_d2.2_h0.1", 0, geometry, np.zeros(1), np.zeros(1), np.zeros(1), 0.0, 60,
               path, {"threads": 1})


def test_a_bias_policy_drives_every_joint_alike_on_the_walker_and_sac_does_not(tmp_path: Path):
    """From the control Walker2d receives (data.ctrl) over a real episode: bias alone is one action on all six
    joints (share 1), an untrained SAC's six outputs are not."""
    from ist.study.shared import policy_controls

    inputs = ROOT / "study" / "walker2d" / "inputs"
    params = {"body": "walker2d", "transfer": {"input_clip": 5.0, "skill_obs": "terrain",
                                              "max_steps": {"ist": 60, "pst": 60, "pss": 60, "sac": 60}}}
    bias_ctrl, _ = policy_controls(_run(tmp_path, "bias", "walker2d", params, inputs), params, inputs_dir=inputs)
    assert bias_ctrl.shape[1] == 6 and 0 < len(bias_ctrl) <= 60
    assert np.abs(bias_ctrl - bias_ctrl[:, :1]).max() == 0.0 and np.abs(bias_ctrl).max() > 0
    assert shared_share(bias_ctrl) == pytest.approx(1.0)
    sac_ctrl, _ = policy_controls(_run(tmp_path, "sac", "walker2d", params, inputs), params, inputs_dir=inputs)
    assert shared_share(sac_ctrl) < 0.9


def test_the_shared_table_is_one_row_a_method_and_the_mean_over_its_seeds():
    rows = [{"method": m, "alpha": "auto", "family": "hch", "level": "hch_d2.2_h0.1", "seed": s, "success": s == 0,
             "steps": 10, "shared": v, "mean_abs": 0.5} for m, s, v in (("bias", 0, 1.0), ("bias", 1, 1.0),
                                                                        ("ist", 0, 0.6), ("ist", 1, 0.8))]
    md = shared_markdown(rows, {"hch_d2.2_h0.1": "HCH d=2.2 h=0.1"}, {"bias": "bias alone", "ist": "IST"})
    assert "| bias alone | 1.00 (\\|u\\| 0.50), 1/2 |" in md  # the table escapes the cell's pipes
    assert "0.70 (" in md and md.splitlines()[0].startswith("| method | HCH d=2.2 h=0.1 |")
