"""The methods of the paper, in one table: label, colour, order, stored best and deployment.

Figures, the README's paper-vs-hebbx report and the statistics tables all read this table,
so a method is spelled, coloured and ordered the same everywhere. A spec's `method_labels`
still wins in its own tables (the user's choice); this table is the default.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Method:
    key: str  # the controller label in the specs and the store
    label: str  # the paper's spelling
    colour: str
    best: str | None = None  # reference of its stored best controller (swarm methods)
    # deployed with a switch table derived from this ratio experiment (scalability.toml)
    ratio_experiment: str | None = None


# In the paper's order. Colours: the paper's where it names them (Hebbian blue, Baseline
# orange; MARL figure: MADDPG yellow, MATD3 green, Baseline grey); the rest stay distinct.
METHODS: tuple[Method, ...] = (
    Method("baseline", "Baseline", "#ff7f0e", "best:evolution/baseline"),
    Method("baseline_a", "Baseline-A", "#8c564b", "best:evolution/baseline_a", "ratios"),
    Method(
        "baseline_reservoir", "Baseline (reservoir)", "#ffbb78", "best:evolution/baseline_reservoir"
    ),
    Method(
        "baseline_a_reservoir",
        "Baseline-A (reservoir)",
        "#c49c94",
        "best:evolution/baseline_a_reservoir",
        "ratios_reservoir",
    ),
    Method("hebbian_1", "Hebbian-1", "#17becf", "best:evolution_single/hebbian"),
    Method("recurrent", "Recurrent", "#9467bd", "best:evolution/recurrent"),
    Method("hebbian", "Hebbian", "#1f77b4", "best:evolution/hebbian"),
    Method("maddpg", "MADDPG", "#e6b400"),
    Method("matd3", "MATD3", "#2ca02c"),
)
BY_KEY: dict[str, Method] = {m.key: m for m in METHODS}
# the swarm methods with a stored best, in the paper's order (figures' rows and legends)
SWARM_ORDER: tuple[str, ...] = tuple(m.key for m in METHODS if m.best)
FALLBACK_COLOURS = ("#d62728", "#e377c2", "#7f7f7f", "#bcbd22", "#393b79", "#637939")
MARL_BASELINE_COLOUR = "#7f7f7f"  # the paper's MARL figure draws Baseline grey


def method_key(name: str) -> str:
    return str(name).strip().lower().replace("-", "_").replace(" ", "_")


def method(name: str) -> Method | None:
    """The table's entry for a name in any spelling ('Baseline-A', 'baseline_a'), or None."""
    return BY_KEY.get(method_key(name))


def method_label(name: str) -> str:
    """Paper spelling of a method name ('baseline_a' -> 'Baseline-A'); others unchanged."""
    entry = method(name)
    return entry.label if entry else str(name)
