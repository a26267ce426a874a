import pytest

from ist.markdown import markdown_table


def test_a_table_has_its_header_rule_and_rows_and_escapes_pipes():
    out = markdown_table(["method", "rate"], [["ist", "46.4 [38.2, 55.1]"], ["a|b", 0.5], ["", "x"]], align=["", "r"])
    assert out == ("| method | rate |\n|---|---:|\n| ist | 46.4 [38.2, 55.1] |\n| a\\|b | 0.5 |\n| | x |\n")


def test_a_row_of_another_width_or_a_bad_alignment_is_refused():
    with pytest.raises(ValueError, match=r"row 1 has 1 cells, the header 2"):
        markdown_table(["a", "b"], [[1, 2], [3]])
    with pytest.raises(ValueError, match=r"align must give one of"):
        markdown_table(["a"], [], align=["x"])
