import numpy as np
import pytest

from ist.report import bootstrap_ci, flat_metrics, smooth, success_cell, success_table, table_markdown


def test_success_cell_dash_for_never_and_ci_for_seeds():
    assert success_cell([0.0, 0.0]) == "—"
    assert success_cell([0.932]) == "93.2%"
    cell = success_cell([0.5, 0.7, 0.6])
    assert cell.startswith("60.0% [") and cell.endswith("]")
    lo, hi = bootstrap_ci([0.5, 0.7, 0.6])
    assert 0.5 <= lo < 0.6 < hi <= 0.7


def test_bootstrap_interval_is_seeded_and_narrows_with_more_data():
    rng = np.random.default_rng(0)
    small, large = rng.normal(size=5), rng.normal(size=500)
    assert bootstrap_ci(small) == bootstrap_ci(small)
    w_small = np.subtract(*bootstrap_ci(small)[::-1])
    w_large = np.subtract(*bootstrap_ci(large)[::-1])
    assert w_large < w_small / 3


def test_table_has_methods_as_rows_and_levels_grouped_by_family():
    runs = [{"method": m, "level": lvl, "success_rate": r, "eval_success_rate": r, "mean_return": 1.0}
            for m, r in (("ist", 0.9), ("sac", 0.0)) for lvl in ("hch_a", "hca_b")]
    df = success_table(runs, ["ist", "sac"], [("hch", "hch_a"), ("hca", "hca_b")], {"hch_a": "d=2.2 h=0.3"})
    assert list(df.index) == ["IST", "SAC"]
    assert list(df.columns) == [("HCH", "d=2.2 h=0.3"), ("HCA", "hca_b")]
    md = table_markdown(df).splitlines()
    assert md[0] == "| Environment | HCH | HCA |"
    assert md[3] == "| IST | 90.0% | 90.0% |" and md[4] == "| SAC | — | — |"
    metrics = flat_metrics(runs)
    assert metrics["ist.hch_a.success_rate"] == pytest.approx(0.9)
    assert all("." in k for k in metrics)


def test_smooth_is_trailing_mean():
    np.testing.assert_allclose(smooth([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])
