"""Baseline-A's switch table from a stored ratio experiment: its cells read from the store
(the start light of each job's world, the mean fitness of its trials) and derived by
hebbx.core.switching."""

from __future__ import annotations

import math
from collections import defaultdict

from hebbx.core.switching import SwitchTableError, derive


def start_light(world: dict) -> float:
    """The light at the centre of a start box of a circle-start world (its spawn radius from
    the light centre, along +x: the circular map is symmetric)."""
    from hebbx.sim.maps import light
    from hebbx.tasks.swarm import world_from

    cfg = world_from(world)
    cx, cy = cfg.centre
    return float(light(cfg, cx + cfg.spawn_radius, cy))


def from_store(store, experiment: str, profile: str, thresholds: tuple[float, ...]):
    """Read the ratio experiment's stored trials and derive the switch (see `derive`)."""
    where = f"switch table 'from:{experiment}' (profile {profile!r}, store {store.root})"
    manifest = store.read_plan(experiment, profile)
    if manifest is None:
        raise SwitchTableError(f"{where}: {store.no_results(experiment, profile)}")
    jobs = {j["id"]: j for j in manifest["jobs"]}
    done = store.completed(experiment, profile, columns=())
    if not jobs or any(j not in done for j in jobs):
        raise SwitchTableError(
            f"{where}: not every job is finished; run that experiment to completion first"
        )
    table = store.read_table(experiment, profile, "trials", job_ids=list(jobs))
    if table is None:
        raise SwitchTableError(f"{where}: no trials stored")
    sums: dict[str, list[float]] = defaultdict(list)
    for job_id, fitness in zip(
        table.column("job_id").to_pylist(), table.column("fitness").to_pylist(), strict=True
    ):
        sums[job_id].append(fitness)
    cells = []
    for job_id, values in sums.items():
        config = jobs[job_id]["config"]
        split = config["controller"].get("group_split", 0.5)
        if not isinstance(split, int | float) or not values:
            raise SwitchTableError(f"{where}: job {job_id} has no group_split")
        cells.append(
            {
                "split": float(split),
                "light": start_light(config.get("world", {})),
                "mean": math.fsum(values) / len(values),
            }
        )
    probs, green, record = derive(cells, thresholds)
    return probs, green, {"experiment": experiment, "profile": profile, **record}
