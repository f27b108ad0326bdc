"""The paper's tables as `hebbx report` reads them from a values file (hebbx/paper_values.toml's
format): a mean the paper prints without a STD, and rows that are not methods."""

import math
from pathlib import Path

from hebbx.analysis.report import paper_cells, paper_vs_hebbx
from hebbx.store import Store

VALUES = """
[grid]
title = "Ratios"
experiment = "nowhere"
row_header = "start"
conditions = ["4:0", "0:4"]
method_labels = {"0.0" = "r_dist 0.00"}
[grid.values]
"0.0" = [0.69, 0.82]
"12.0" = [0.47, [0.21, 0.05]]
"""


def test_a_mean_without_a_std_and_a_row_that_is_not_a_method(tmp_path: Path):
    import tomllib

    table = tomllib.loads(VALUES)["grid"]
    cells = paper_cells(table)
    assert cells["0.0"][0][0] == 0.69 and math.isnan(cells["0.0"][0][1])
    assert cells["12.0"][1] == (0.21, 0.05)
    (tmp_path / "values.toml").write_text(VALUES)
    text = paper_vs_hebbx(Store(tmp_path / "results"), "default", tmp_path / "values.toml", None)
    lines = text.splitlines()
    assert "| start | 4:0 | 0:4 |" in lines
    # the table's own row name; a mean alone where the paper gives no STD
    assert "| r\\_dist 0.00 | 0.69 \\| not run | 0.82 \\| not run |" in lines
    # a row without a label keeps its key; a cell with a STD prints it
    assert "| 12.0 | 0.47 \\| not run | 0.21 ± 0.050 \\| not run |" in lines
