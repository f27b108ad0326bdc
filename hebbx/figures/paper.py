"""Every figure of the paper's swarm half, drawn from the experiments in a result store.

`paper_figures(store, profile, out_dir)` draws what the stored experiments allow and returns
the paths written, plus a list of what it skipped and why (an experiment not run yet).
Controllers for trajectories and weight dynamics are the stored best ones ("best:" references,
resolved exactly as the retest specs resolve them).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hebbx.core.budget import SWARM_SIZE
from hebbx.core.methods import BY_KEY, SWARM_ORDER, method_label
from hebbx.figures.arena import Trajectory, plot_light_maps, plot_trajectories
from hebbx.figures.bars import plot_reality_gap
from hebbx.figures.curves import plot_architecture_grid, plot_learning_curves, plot_marl_curves
from hebbx.figures.dynamics import plot_weight_dynamics, trial_from_records
from hebbx.figures.scaling import plot_fitness_by_size

TRAJECTORY_ARENAS = ("circular", "linear", "bimodal", "rosenbrock", "dynamic")
_ARCH = re.compile(r"^d(\d+)w(\d+)$")


def best_controller(store, profile: str, label: str):
    """(Controller, genome) of a method's stored best, or None if not evolved yet."""
    from hebbx.pipeline.genomes import stored_genome
    from hebbx.tasks.swarm import controller_from

    try:
        genome, spec = stored_genome(store, BY_KEY[label].best, profile)
    except ValueError:  # not evolved (or not finished) in this store yet
        return None
    if BY_KEY[label].ratio_experiment:  # deployed as the specs deploy it (scalability.toml)
        spec = {**spec, "switch_interval_s": 0.0, **_derived_switch(store, profile, label)}
    return controller_from(spec), np.asarray(genome, dtype=np.float64)


def _derived_switch(store, profile: str, label: str) -> dict:
    """The pair's switch probabilities from its stored ratio table; the paper's table when
    that experiment has not been run."""
    from hebbx.control.registry import Controller
    from hebbx.core.switching import SwitchTableError
    from hebbx.pipeline.switch_tables import from_store

    try:
        probs, green, _ = from_store(
            store, BY_KEY[label].ratio_experiment, profile, Controller.switch_thresholds
        )
    except SwitchTableError:
        return {}
    return {"switch_probs": list(probs), "green_set": green}


def _table(store, experiment: str, profile: str, name: str) -> pa.Table | None:
    return store.read_table(experiment, profile, name)


def _evolution_curves(store, profile, out):
    evo = _table(store, "evolution", profile, "generations")
    if evo is None:
        return None
    parts = [evo.select(["controller", "run", "generation", "best"])]
    single = _table(store, "evolution_single", profile, "generations")
    if single is not None:
        single = single.select(["controller", "run", "generation", "best"])
        single = single.set_column(
            0, "controller", pa.array(["hebbian_1"] * single.num_rows, pa.string())
        )
        parts.append(single)
    table = pa.concat_tables(parts)
    present = set(table.column("controller").to_pylist())
    return plot_learning_curves(
        table,
        out,
        "learning_curves",
        method_col="controller",
        methods=[m for m in SWARM_ORDER if m in present],
        ylim=(0.0, 1.0),
    )


def _architecture(store, profile, out):
    gens = _table(store, "architecture", profile, "generations")
    if gens is None:
        return None
    labels = gens.column("controller").to_pylist()
    depth, width = zip(
        *[tuple(int(v) for v in _ARCH.match(lab).groups()) for lab in labels], strict=True
    )
    table = {
        "depth": np.array(depth),
        "width": np.array(width),
        "run": np.array(gens.column("run").to_pylist()),
        "generation": gens.column("generation").to_numpy(),
        "best": gens.column("best").to_numpy(),
    }
    return plot_architecture_grid(table, out, "architecture_grid", ylim=(0.0, 1.0))


def _record(
    controller,
    genome,
    arena: str,
    trial_s: float | None,
    seed: int,
    every_s: float,
    weights: bool = False,
    swarm_size: int = SWARM_SIZE,
):
    from hebbx.tasks.swarm import record_trial, world_from

    spec: dict = {"arena": arena}
    if trial_s is not None:
        spec["trial_s"] = trial_s
        if arena == "dynamic":
            spec["switch_time_s"] = trial_s / 2
    cfg = world_from(spec)
    every = max(1, int(round(every_s / cfg.dt)))
    state, rec = record_trial(controller, genome, cfg, seed, swarm_size, every, weights)
    return cfg, state, rec


def _trajectories(store, profile, out, trial_s):
    rows = []
    for label in SWARM_ORDER:
        best = best_controller(store, profile, label)
        if best is None:
            continue
        row = []
        for arena in TRAJECTORY_ARENAS:
            cfg, _, rec = _record(*best, arena, trial_s, seed=0, every_s=1.0)
            row.append(
                Trajectory(
                    f"{method_label(label)}, {arena}", rec["pos"][0], rec["step"] * cfg.dt, cfg
                )
            )
        rows.append(row)
    return plot_trajectories(rows, out, "trajectories") if rows else None


def _dynamics(store, profile, out, trial_s):
    best = best_controller(store, profile, "hebbian")
    if best is None:
        return None
    trials = []
    switch_s = None
    for arena in ("circular", "dynamic"):
        cfg, state, rec = _record(*best, arena, trial_s, seed=0, every_s=1.0, weights=True)
        if arena == "dynamic":
            switch_s = cfg.switch_time_s
        trials.append(trial_from_records(rec, cfg.dt, state.weights[0].T, state.t))
    return plot_weight_dynamics(trials[0], trials[1], switch_s, out, "weight_dynamics")


def _reality_gap(store, profile, out):
    trials = _table(store, "reality_gap", profile, "trials")
    if trials is None:
        return None
    present = set(trials.column("controller").to_pylist())
    return plot_reality_gap(
        trials,
        out,
        "reality_gap",
        method_col="controller",
        methods=[m for m in SWARM_ORDER if m in present],
    )


# the two readings of the method: each profile's figure also shows the other where stored
_OTHER_READING = {"paper": "paper-code", "paper-code": "paper"}


def scalability_cells(store, profile: str) -> dict[str, dict[str, tuple[np.ndarray, ...]]]:
    """{reading: {method: (sizes, means, 95% CI lows, highs)}} of the stored Scalability
    trials, sighted (the world labelled so, or the only one), of ``profile`` and the other
    reading's profile where stored."""
    from hebbx.stats import describe

    readings = {}
    for label in (profile, _OTHER_READING.get(profile)):
        trials = _table(store, "scalability", label, "trials") if label else None
        if trials is None:
            continue
        has_world = "world" in trials.column_names  # a world axis: its labels
        worlds = set(trials.column("world").to_pylist()) if has_world else set()
        if "sighted" in worlds:
            trials = trials.filter(pc.equal(trials.column("world"), "sighted"))
        elif len(worlds) > 1:
            continue  # no world says which is the table's
        controllers = np.array(trials.column("controller").to_pylist())
        sizes = np.array([int(s) for s in trials.column("swarm_size").to_pylist()])
        fitness = trials.column("fitness").to_numpy()
        known = [m for m in SWARM_ORDER if m in set(controllers)]
        cells = {}
        for method in known + sorted(set(controllers) - set(known)):
            points = []
            for size in sorted(set(sizes[controllers == method])):
                cell = describe(fitness[(controllers == method) & (sizes == size)])
                points.append((size, cell.mean, cell.ci_low, cell.ci_high))
            cells[method] = tuple(np.array(c, dtype=np.float64) for c in zip(*points, strict=True))
        readings[label] = cells
    return readings


def _scalability(store, profile, out):
    """Fitness against swarm size beside the paper's Scalability table."""
    import tomllib

    from hebbx.analysis.report import PAPER_VALUES, paper_cells

    readings = scalability_cells(store, profile)
    if not readings:
        return None
    table = tomllib.loads(PAPER_VALUES.read_text())["scalability"]
    sizes = np.array([int(c) for c in table["conditions"]])
    order = np.argsort(sizes)
    paper = {}
    for method, cells in paper_cells(table).items():
        values = np.array(cells, dtype=np.float64)[order]
        paper[method] = (sizes[order], values[:, 0], values[:, 1])
    return plot_fitness_by_size(readings, paper, out, "scalability_by_size")


def _marl(store, profile, out):
    curve = _table(store, "marl", profile, "curve")
    if curve is None:
        return None
    needed = ["method", "env", "run", "step", "episode_return"]
    missing = [c for c in needed if c not in curve.column_names]
    if missing:
        raise ValueError(f"marl curve table lacks columns {missing}")
    curve = curve.filter(pc.is_valid(curve.column("episode_return")))
    return plot_marl_curves(curve.select(needed), out, "marl_curves")


def paper_figures(
    store,
    profile: str,
    out_dir: Path,
    trial_s: float | None = None,
    echo: Callable[[str], None] = print,
) -> list[Path]:
    """Draw every figure whose experiment is stored. trial_s shortens the re-simulated
    trials (trajectories, weight dynamics); None keeps each arena's 600 s."""
    out_dir = Path(out_dir)
    written: list[Path] = list(plot_light_maps(out_dir))
    steps = [
        ("learning curves", "evolution", lambda: _evolution_curves(store, profile, out_dir)),
        ("architecture grid", "architecture", lambda: _architecture(store, profile, out_dir)),
        ("trajectories", "evolution", lambda: _trajectories(store, profile, out_dir, trial_s)),
        ("weight dynamics", "evolution", lambda: _dynamics(store, profile, out_dir, trial_s)),
        ("reality-gap bars", "reality_gap", lambda: _reality_gap(store, profile, out_dir)),
        ("fitness by swarm size", "scalability", lambda: _scalability(store, profile, out_dir)),
        ("MARL curves", "marl", lambda: _marl(store, profile, out_dir)),
    ]
    for what, experiment, draw in steps:
        paths = draw()
        if paths is None:
            echo(f"skipped {what}: experiment {experiment!r} has no results in profile {profile!r}")
            continue
        written.extend(paths)
    return written
