"""The one table of methods: figures, report and tables spell and colour a method alike."""

from hebbx.analysis import tables
from hebbx.core import methods
from hebbx.core.methods import BY_KEY, SWARM_ORDER, method_label
from hebbx.figures.common import method_colours


def test_every_swarm_method_has_a_best_and_the_paper_order():
    assert SWARM_ORDER == (
        "baseline",
        "baseline_a",
        "baseline_reservoir",
        "baseline_a_reservoir",
        "hebbian_1",
        "recurrent",
        "hebbian",
    )
    assert {k for k in SWARM_ORDER if BY_KEY[k].ratio_experiment} == {
        "baseline_a",
        "baseline_a_reservoir",
    }


def test_figures_and_tables_read_the_same_labels():
    assert method_label("Baseline-A") == "Baseline-A" == method_label("baseline_a")
    assert method_colours(["hebbian", "baseline"]) == {"hebbian": "#1f77b4", "baseline": "#ff7f0e"}
    fmt = tables.TableFormat(method_labels={"hebbian": "Hebbian (ours)"})
    assert tables._method_label(fmt, "hebbian") == "Hebbian (ours)"  # the spec's choice wins
    assert tables._method_label(fmt, "baseline_a") == "Baseline-A"  # else the table's
    assert tables._method_label(fmt, "d2w9") == "d2w9"
    assert len({m.colour for m in methods.METHODS}) == len(methods.METHODS)
