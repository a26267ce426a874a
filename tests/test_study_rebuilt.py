"""ist.study.rebuilt (`ist study rebuilt`): study levels on skills built by another CPU, beside the study's cells."""

import hashlib
from pathlib import Path

import pytest
import yaml
from test_study import FLAGS, HCH, write_run

from ist.params import ParamError
from ist.study import rebuilt
from ist.study import train as training
from ist.study.bootstrap import bootstrap_difference_ci
from ist.study.load import load_runs
from ist.study.studies import FIRST
from ist.study.tables import verdict
from tiny_project import link_project

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    """The module the command runs (ist.study.rebuilt)."""
    return rebuilt


def test_the_comparison_is_each_rebuilt_cell_minus_the_studys_with_the_studys_bootstrap(tmp_path):
    stage = _load("_study_rebuilt1")
    study, rebuilt = tmp_path / "study", tmp_path / "rebuilt"
    for seed, flags in FLAGS.items():  # the study's IST: rates 0.5, 1.0, 0.25 a seed
        write_run(study, "auto", "ist", "hch", HCH[0], seed, flags)
        write_run(study, "auto", "pst", "hch", HCH[0], seed, [0, 0, 0, 0])
        write_run(study, "auto", "pss", "hch", HCH[0], seed, [1, 0, 0, 0])
    write_run(rebuilt, "auto", "pss", "hch", HCH[0], 0, [1, 1, 0, 0])  # written first, listed last (the table's order)
    rebuilt_flags = {0: [1, 1, 1, 1], 1: [1, 1, 0, 0], 2: [0, 0, 0, 0]}  # rates 1.0, 0.5, 0.0
    for seed, flags in rebuilt_flags.items():
        write_run(rebuilt, "auto", "ist", "hch", HCH[0], seed, flags)
        write_run(rebuilt, "auto", "pst", "hch", HCH[0], seed, [0, 0, 0, 0])
    write_run(rebuilt, "auto", "ist", "hch", HCH[1], 0, [1, 1, 1, 1])  # no study cell beside it: left out
    df = stage.comparison(load_runs(rebuilt), load_runs(study))
    assert list(df.columns) == list(stage.COLUMNS)
    assert [(r.method, r.level) for r in df.itertuples()] == [("ist", "hch_d2.2_h0.3"), ("pst", "hch_d2.2_h0.3"),
                                                              ("pss", "hch_d2.2_h0.3")]
    ist = df.iloc[0]
    assert ist.rebuilt == pytest.approx(0.5) and ist.study == pytest.approx(1.75 / 3)
    assert ist.difference == pytest.approx(0.5 - 1.75 / 3)
    lo, hi = bootstrap_difference_ci(list(rebuilt_flags.values()), list(FLAGS.values()))
    assert (ist.ci_low, ist.ci_high) == pytest.approx((lo, hi)) and lo < ist.difference < hi
    assert df.iloc[1][["rebuilt", "study", "difference", "ci_low", "ci_high"]].tolist() == [0, 0, 0, 0, 0]
    ranks = stage.ranking(load_runs(rebuilt), load_runs(study))  # IST - PST within each set: 0.5 - 0 rebuilt, 1.75 / 3 - 0 in the study
    assert ranks[["level", "versus"]].values.tolist() == [["hch_d2.2_h0.3", "pst"], ["hch_d2.2_h0.3", "pss"]]
    assert (ranks.difference[0], ranks.difference_study[0]) == pytest.approx((0.5, 1.75 / 3))
    assert ranks.ci_low[0] < 0.5 < ranks.ci_high[0] and ranks.ci_low_study[0] < 1.75 / 3 < ranks.ci_high_study[0]
    md = stage.comparison_markdown(df, {"cpu": "Intel Xeon", "torch_cpu_capability": "AVX512",
                                        "source": {"data/skills": "a.dir", "data/collect": "b.dir"}}, ranks)
    assert "| IST | hch_d2.2_h0.3 | 50.0 [" in md and f"| {100 * (0.5 - 1.75 / 3):+.1f} [".replace("-", "−") in md
    assert "Intel Xeon (torch CPU capability AVX512), data/skills a.dir, data/collect b.dir" in md and "| hch_d2.2_h0.3 | PST | +50.0 [" in md
    verdicts = [verdict(r.ci_low, r.ci_high, above="other build higher", below="other build lower") for r in df.itertuples()]
    verdicts += [verdict(lo, hi) for r in ranks.itertuples() for lo, hi in ((r.ci_low, r.ci_high),
                                                                           (r.ci_low_study, r.ci_high_study))]
    assert md.count("cannot tell") == verdicts.count("cannot tell") and md.count("IST leads") == verdicts.count(
        "IST leads") > 0  # the study: IST (0.5, 1.0, 0.25) above PST (0, 0, 0)


def test_train_refuses_the_studys_build_and_trains_one_level_below_its_own_root_on_another(tmp_path, monkeypatch):
    tmp = link_project(tmp_path / "proj")  # its study/inputs written from its data/: the study's build
    (tmp / "study" / "params.yaml").write_bytes((ROOT / "study" / "params.yaml").read_bytes())
    monkeypatch.chdir(tmp)
    stage = _load("_study_rebuilt2")
    trained = []
    monkeypatch.setattr(training, "train_unit",
                        lambda params, unit, root, inputs_dir: trained.append((unit, root, inputs_dir)))
    out = tmp / "rebuilt"
    with pytest.raises(ParamError, match=r"the work tree's skills are the build study/inputs was written from: "
                                         r"train the study's unit instead \(`ist study train auto-ist-hch`\)"):
        stage.train("ist", "hch_d2.2_h0.3", out)
    skills = tmp / "data" / "skills" / "skills.pt"
    skills.write_bytes(b"distilled on another CPU")
    with pytest.raises(ParamError, match=r"one of its unit's levels \(hch_d2\.2_h0\.3, hch_d3\.2_h0\.3, "
                                         r"hch_d3\.2_h0\.35\), got ist hch_d9"):
        stage.train("ist", "hch_d9", out)
    with pytest.raises(ParamError, match=r"a skill method"):
        stage.train("sac", "hch_d2.2_h0.3", out)
    assert trained == [] and not out.exists()  # refused before anything was written
    stage.train("pss", "hch_d3.2_h0.3", out)
    (unit, root, inputs_dir), = trained
    assert (unit.name, [lv.name for lv in unit.levels], unit.shards, unit.seeds) == \
        ("auto-pss-hch", ["hch_d3.2_h0.3"], 1, (0, 1, 2))
    assert root == out / "runs" and inputs_dir is None  # the work tree's data/, not the study's inputs
    rec = yaml.safe_load((out / "inputs.json").read_text())
    entry = '[{"md5": "%s", "relpath": "skills.pt"}]' % hashlib.md5(b"distilled on another CPU").hexdigest()
    assert rec["source"]["data/skills"] == hashlib.md5(entry.encode()).hexdigest() + ".dir"  # as dvc.lock writes it
    assert rec["source"]["data/collect"] == yaml.safe_load((tmp / "study/inputs/inputs.json").read_text())[
        "source"]["data/collect"] and rec["cpu"]
    stage.train("ist", "hch_d2.2_h0.3", out, alpha=0.5)  # the temperature arm's unit, its one level
    assert (trained[-1][0].name, trained[-1][0].alpha, [lv.name for lv in trained[-1][0].levels]) == \
        ("0.5-ist-hch", "0.5", ["hch_d2.2_h0.3"])
    with pytest.raises(ParamError, match=r"unknown study unit '0\.7-ist-hch'; allowed: .*0\.5-ist-hch"):
        stage.train("ist", "hch_d2.2_h0.3", out, alpha="0.7")
    with pytest.raises(ParamError, match=r"--alpha: alpha must be 'auto' or a number, got 'hot'"):
        stage.train("ist", "hch_d2.2_h0.3", out, alpha="hot")
    del trained[1:]
    skills.write_bytes(b"distilled on a third CPU")
    with pytest.raises(ParamError, match=r"inputs\.json names other rebuilt inputs than the work tree's"):
        stage.train("pss", "hch_d3.2_h0.35", out)
    assert len(trained) == 1
    assert yaml.safe_load((out / "inputs.json").read_text()) == rec  # the first rebuild's record kept


def test_the_arm_is_each_method_at_its_fixed_alpha_minus_itself_at_auto_within_each_set(tmp_path):
    stage = _load("_study_rebuilt3")
    study, rebuilt = tmp_path / "study", tmp_path / "rebuilt"
    for seed, flags in FLAGS.items():  # auto rates 0.5, 1.0, 0.25 in both sets; the study's arm not run yet
        for root in (study, rebuilt):
            write_run(root, "auto", "ist", "hch", HCH[0], seed, flags)
        write_run(rebuilt, "0.5", "ist", "hch", HCH[0], seed, [1, 1, 1, 1])  # rate 1.0 at alpha 0.5
    write_run(study, "0.5", "sac", "hch", HCH[0], 0, [0, 0, 0, 0])  # no sac at auto: no row
    temps = stage.temperature(load_runs(rebuilt), load_runs(study), 0.5)
    assert temps[["method", "level", "alpha"]].values.tolist() == [["ist", "hch_d2.2_h0.3", "0.5"]]
    r = temps.iloc[0]
    assert r.difference == pytest.approx(1.0 - 1.75 / 3) and r.ci_low <= r.difference <= r.ci_high
    assert r.difference_study != r.difference_study  # NaN: the study has no IST at 0.5
    assert stage.comparison(load_runs(rebuilt), load_runs(study)).level.tolist() == ["hch_d2.2_h0.3"]  # the arm has no study cell
    md = stage.comparison_markdown(stage.comparison(load_runs(rebuilt), load_runs(study)), {"cpu": "AMD EPYC", "torch_cpu_capability": "AVX2",
                                                                     "source": {"data/skills": "a.dir", "data/collect": "b.dir"}}, None, temps)
    cell = f"{100 * (1.0 - 1.75 / 3):+.1f} [".replace("-", "−")
    assert f"| hch_d2.2_h0.3 | IST | {cell}" in md and md.rstrip().endswith("| not run |")
    assert "Method: 0.5 − auto" in md


def test_the_other_build_lives_in_the_studys_root_and_compare_needs_a_trained_level(tmp_path):
    assert rebuilt.default_out(FIRST) == Path("study/xeon-skills")  # the first study's other build, where it was
    with pytest.raises(ParamError, match=r"inputs\.json is missing: train a level first \(ist study rebuilt train"):
        rebuilt.compare(tmp_path / "none", FIRST.under(ROOT))
