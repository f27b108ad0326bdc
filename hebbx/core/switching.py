"""Baseline-A's switching probabilities derived from its own ratio table (paper, Methods).

The ratio experiment retests the best Baseline-A pair with fixed sub-group shares of network 0
(`group_split`) from several starting distances. Each start reads a light level; each light
band of the deployed switch takes its P(green) from the best ratio cell (highest mean fitness)
of the starts that read in that band (the mean of their shares when several do), and "green"
is the network favoured at the brightest start. A spec asks for this with
`switch_probs = "from:ratios"` on a Baseline-A controller; hebbx.pipeline.switch_tables reads
the cells from the store.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

PREFIX = "from:"


class SwitchTableError(ValueError):
    """A switch table that cannot be derived (a bad reference, a ratio experiment not run)."""


def parse(text: str) -> str:
    """'from:EXPERIMENT' -> EXPERIMENT."""
    if not text.startswith(PREFIX) or not text[len(PREFIX) :] or "/" in text:
        raise SwitchTableError(
            f"bad table reference {text!r}: use 'from:EXPERIMENT' "
            "(a ratio experiment such as 'from:ratios')"
        )
    return text[len(PREFIX) :]


def derive(
    cells: list[dict[str, Any]], thresholds: tuple[float, ...]
) -> tuple[tuple[float, ...], int, dict]:
    """cells: {"split": share of network 0, "light": start light, "mean": mean fitness}.
    Returns (P(green) per band, green set, a record of the choice)."""
    by_light: dict[float, list[dict]] = defaultdict(list)
    for cell in cells:
        by_light[cell["light"]].append(cell)
    best = {lt: max(group, key=lambda c: (c["mean"], c["split"])) for lt, group in by_light.items()}
    brightest = max(best)
    green = 0 if best[brightest]["split"] >= 0.5 else 1

    def share(cell):
        return cell["split"] if green == 0 else 1.0 - cell["split"]

    bands: dict[int, list[float]] = defaultdict(list)
    for lt, cell in best.items():
        bands[sum(lt > t for t in thresholds)].append(share(cell))
    n_bands = len(thresholds) + 1
    missing = [b for b in range(n_bands) if b not in bands]
    if missing:
        raise SwitchTableError(
            f"no start reads in light band(s) {missing} "
            f"(starts read {sorted(round(x, 1) for x in best)})"
        )
    probs = tuple(float(sum(bands[b]) / len(bands[b])) for b in range(n_bands))
    record = {
        "green_set": green,
        "switch_probs": list(probs),
        "best_split_by_start_light": {f"{lt:.1f}": best[lt]["split"] for lt in best},
    }
    return probs, green, record
