"""The methods' registry: one record a method, and what the rest of the code reads from it."""

import pytest

from ist import methods, params, runs


def test_the_registry_holds_the_papers_four_first_then_the_others():
    assert methods.PAPER_METHODS == ("ist", "pst", "pss", "sac") == params.METHODS
    assert methods.ALL_METHODS == ("ist", "pst", "pss", "sac", "ist_published", "bias") == params.ALL_METHODS
    assert [methods.get(m).paper_row for m in methods.ALL_METHODS] == ["ist", "pst", "pss", "sac", "ist", "ist"]
    colours = [methods.colour(m) for m in methods.ALL_METHODS]
    assert len(set(colours)) == len(colours)  # one colour a method, in every figure
    assert methods.label("ist") == "IST" and methods.label("unknown") == "unknown"
    assert sorted(["bias", "zzz", "sac", "ist"], key=methods.order_key) == ["ist", "sac", "bias", "zzz"]
    with pytest.raises(ValueError, match=r"unknown method 'ppo'; allowed: ist, pst, pss, sac, ist_published, bias"):
        methods.get("ppo")


def test_a_record_must_be_consistent():
    with pytest.raises(ValueError, match=r"action must be one of compose, select, raw"):
        methods.Method("x", "X", "k", "blend", "primitive", "ist")
    with pytest.raises(ValueError, match=r"reads skills exactly when its action is not raw"):
        methods.Method("x", "X", "k", "raw", "primitive", "sac")


def test_the_runs_read_upstream_what_the_records_say():
    assert runs.UPSTREAM["ist"] == ("data/skills/skills.pt", "distill_skills")
    assert runs.UPSTREAM["pss"] == runs.UPSTREAM["pst"] == ("data/diayn/policy.pt", "pretrain_diayn")
    assert "bias" not in runs.UPSTREAM and "sac" not in runs.UPSTREAM
    assert set(runs.BOUNDED) == {"ist", "pst", "pss", "ist_published"}
    assert runs.DIRS == {"ist": {"skills_dir": "data/skills"}, "pst": {"diayn_dir": "data/diayn"},
                         "pss": {"diayn_dir": "data/diayn"}}


def test_the_env_a_method_sees_follows_its_action():
    """compose: weights and one bias over k skills (k + 1 outputs); raw: the env's own 6 joints."""
    from ist import transfer

    assert transfer.COMPOSING == ("ist", "pst", "ist_published", "bias")
    env = transfer.make_method_env("bias", "hch", {"d": 2.2, "h": 0.3}, 10, bias_skills=3)
    try:
        assert env.action_space.shape == (4,) and env.mode == "compose"
        env.reset(seed=0)
        _, _, _, _, info = env.step([0.0, 0.0, 0.0, 0.7])  # no skill moves: clip(b) on every joint
        assert list(info["env_action"]) == pytest.approx([0.7] * 6)
    finally:
        env.close()
    raw = transfer.make_method_env("sac", "hch", {"d": 2.2, "h": 0.3}, 10)
    try:
        assert raw.action_space.shape == (6,) and not isinstance(raw, transfer.SkillActionWrapper)
    finally:
        raw.close()
    with pytest.raises(ValueError, match=r"transfer\.methods: unknown method 'ppo'"):
        transfer.make_method_env("ppo", "hch", {"d": 2.2, "h": 0.3}, 10)


def test_a_method_that_needs_the_authors_skills_is_refused_on_ours():
    from pathlib import Path

    import yaml

    p = yaml.safe_load((Path(__file__).resolve().parents[1] / "params.yaml").read_text())
    p["transfer"]["methods"] = ["ist", "ist_published"]
    with pytest.raises(params.ParamError, match=r"^transfer\.methods: ist_published \(IST composing the authors' "
                                                r"published independent skills as they are\) needs pretrain\.source: "
                                                r"authors .*got pretrain\.source: diayn$"):
        params.validate(p)
