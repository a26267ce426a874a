import numpy as np
import pytest

from ist.report import smooth


def test_smooth_is_trailing_mean():
    np.testing.assert_allclose(smooth([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])


def test_the_default_runs_table_and_metrics_are_the_studys(tmp_path):
    """data/transfer/<method>/<level>/seed<s> (no alpha directory) reads as study runs at the params' alpha, and
    the metrics average each summary key over the seeds, with the study's interval beside."""
    from ist.io import write_json, write_tsv
    from ist.study.load import load_runs
    from ist.study.tables import run_metrics, study_table

    flags = {0: [1, 0, 0, 1], 1: [1, 1, 1, 1]}
    for seed, f in flags.items():
        run = tmp_path / "ist" / "hch_d2.2_h0.3" / f"seed{seed}"
        write_tsv(run / "episodes.tsv", [{"episode": i + 1, "step": 10 * (i + 1), "return": float(s), "length": 10,
                                          "success": s} for i, s in enumerate(f)])
        write_json(run / "summary.json", {"method": "ist", "family": "hch", "level": "hch_d2.2_h0.3", "seed": seed,
                                          "geometry": {"d": 2.2, "h": 0.3}, "success_rate": sum(f) / 4,
                                          "eval_success_rate": float(seed), "mean_return": sum(f) / 4})
    runs = load_runs(tmp_path, alpha="auto")
    assert sorted((r.method, r.seed, r.alpha) for r in runs) == [("ist", 0, "auto"), ("ist", 1, "auto")]
    table = study_table(runs, n_boot=500)
    metrics = run_metrics(runs, table)
    assert metrics["ist.hch_d2.2_h0.3.success_rate"] == pytest.approx(0.75)
    assert metrics["ist.hch_d2.2_h0.3.eval_success_rate"] == pytest.approx(0.5)
    assert 0.0 <= metrics["ist.hch_d2.2_h0.3.ci_low"] < 0.75 < metrics["ist.hch_d2.2_h0.3.ci_high"] <= 1.0
    assert (metrics["ist.hch_d2.2_h0.3.ci_low"], metrics["ist.hch_d2.2_h0.3.ci_high"]) == \
        (table["ci_low"].iloc[0], table["ci_high"].iloc[0])
    assert "ist.hch_d2.2_h0.3.max_abs_zscore" not in metrics  # only where the summaries hold it
