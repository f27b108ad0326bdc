"""CMA-ES (pycma) over any `evaluate(genomes, seed) -> fitness`, checkpointed every generation.

Randomness: pycma draws its samples through a numpy Generator we hand it (option `randn`,
with `seed` = nan so it never touches the global np.random); each generation's evaluation
gets its own SeedSequence child (spawn key (1, generation)). The checkpoint pickles the
optimiser (which holds that Generator) with the records so far, so a resumed run continues to
exactly the numbers an uninterrupted one gives.
"""

from __future__ import annotations

import hashlib
import io
import math
import os
import pickle
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cma
import numpy as np

from hebbx.core.atomic import atomic_write
from hebbx.core.budget import GENERATIONS, POPULATION
from hebbx.core.seeding import child

# evaluate(genomes (pop, G), seed) -> (fitness (pop,), evaluations spent, e.g. env steps)
Evaluate = Callable[[np.ndarray, np.random.SeedSequence], tuple[np.ndarray, int]]

CHECKPOINT_NAME = "cmaes.pkl"


@dataclass(frozen=True)
class CMAConfig:
    population: int = POPULATION
    generations: int = GENERATIONS
    sigma0: float = 1.0
    x0_low: float = -1.0  # x0 ~ U[x0_low, x0_high] (paper: genotype U[-1, 1])
    x0_high: float = 1.0
    separable: bool = False  # diagonal covariance, for genomes of thousands of dimensions
    max_evaluations: int | None = None  # stop once this many evaluations are spent

    def __post_init__(self) -> None:
        if self.population < 2:
            raise ValueError(f"population: must be >= 2, got {self.population}")
        if self.generations < 1:
            raise ValueError(f"generations: must be >= 1, got {self.generations}")
        if not self.sigma0 > 0:
            raise ValueError(f"sigma0: must be > 0, got {self.sigma0}")


@dataclass
class Generation:
    generation: int
    best: float
    median: float
    mean: float
    std: float
    sigma: float
    evaluations: int  # cumulative
    wall_s: float
    best_so_far: float
    best_genome: list[float] = field(repr=False)  # this generation's best


class _GeneratorRandn:
    """pycma's `randn(*shape)` hook, drawing from our own Generator (picklable)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)


def initial_mean(genome_size: int, cfg: CMAConfig, seed: np.random.SeedSequence) -> np.ndarray:
    """Generation 0's mean of a run with this seed (its x0): what a null retest deploys as
    the controller that evolution started from."""
    return np.random.default_rng(child(seed, 2)).uniform(cfg.x0_low, cfg.x0_high, genome_size)


def _new_strategy(genome_size: int, bounds, cfg: CMAConfig, seed: np.random.SeedSequence):
    x0 = initial_mean(genome_size, cfg, seed)
    opts = {
        "popsize": cfg.population,
        "seed": math.nan,  # never reseed the global np.random
        "randn": _GeneratorRandn(np.random.default_rng(child(seed, 0))),
        "verbose": -9,
        "verb_disp": 0,
        "verb_log": 0,
        "maxiter": cfg.generations,
        "tolx": 0,
        "tolfun": 0,
        "tolfunhist": 0,
        "tolstagnation": 10**9,
        "tolflatfitness": 10**9,
    }
    if bounds is not None:
        opts["bounds"] = [bounds[0], bounds[1]]
    if cfg.separable:
        opts["CMA_diagonal"] = True
    return cma.CMAEvolutionStrategy(x0, cfg.sigma0, opts)


CHECKPOINT_MAGIC = b"HEBBXCK1"  # then the SHA-256 of the pickle, then the pickle


def _save(path: Path, payload: dict) -> None:
    data = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
    blob = CHECKPOINT_MAGIC + hashlib.sha256(data).digest() + data
    atomic_write(path, lambda fh: fh.write(blob))


# The module paths this module's classes had in older checkpoints: hebbx.evolve (before the
# name became the public API's function), then hebbx.cmaes (before the move to hebbx.core).
OLD_PATHS = ("hebbx.evolve", "hebbx.cmaes")


class _Unpickler(pickle.Unpickler):
    """Reads a checkpoint whose classes an older hebbx pickled under an old path."""

    def find_class(self, module: str, name: str):
        return super().find_class(__name__ if module in OLD_PATHS else module, name)


def load_checkpoint(path: Path) -> dict:
    """The saved state; raises on any damage. The digest catches bit flips that would
    still unpickle (to wrong numbers); a plain pickle from before the digest still loads."""
    blob = path.read_bytes()
    if blob.startswith(CHECKPOINT_MAGIC):
        digest, data = blob[8:40], blob[40:]
        if hashlib.sha256(data).digest() != digest:
            raise ValueError("checksum mismatch")
    else:
        data = blob
    saved = _Unpickler(io.BytesIO(data)).load()
    if (
        not isinstance(saved, dict)
        or not isinstance(saved.get("records"), list)
        or "es" not in saved
    ):
        raise ValueError("not an evolution checkpoint")
    return saved


def _set_aside(path: Path) -> Path:
    n, target = 1, path.with_name(path.name + ".corrupt")
    while target.exists():
        target, n = path.with_name(f"{path.name}.corrupt.{n}"), n + 1
    os.replace(path, target)
    return target


def run_cmaes(
    evaluate: Evaluate,
    genome_size: int,
    bounds: tuple[float, float] | None,
    cfg: CMAConfig,
    seed: np.random.SeedSequence,
    checkpoint_dir: Path | None = None,
    on_generation: Callable[[Generation], None] | None = None,
    stop_after: int | None = None,
    note: Callable[[str], None] | None = None,
) -> list[Generation]:
    """Maximise fitness with CMA-ES (pycma minimises -F). Returns one record per generation.

    With checkpoint_dir, state is saved after every generation and an existing checkpoint is
    resumed; a damaged one is moved aside (``note`` says so) and the run starts afresh.
    `stop_after` ends the call after that many generations of this call (to test
    interruption); a later call resumes.
    """
    ckpt = Path(checkpoint_dir) / CHECKPOINT_NAME if checkpoint_dir is not None else None
    saved = None
    if ckpt is not None and ckpt.exists():
        try:
            saved = load_checkpoint(ckpt)
        except Exception as exc:  # any damage: unpickling can fail in many ways
            target = _set_aside(ckpt)
            (note or (lambda _text: None))(
                f"checkpoint {ckpt} is corrupt ({type(exc).__name__}: {exc}); moved aside "
                f"to {target.name}; restarting from generation 0"
            )
    if saved is not None:
        es, records = saved["es"], saved["records"]
        best_so_far, evaluations = saved["best_so_far"], saved["evaluations"]
    else:
        es = _new_strategy(genome_size, bounds, cfg, seed)
        records, best_so_far, evaluations = [], -math.inf, 0
    done_here = 0
    while len(records) < cfg.generations:
        if cfg.max_evaluations is not None and evaluations >= cfg.max_evaluations:
            break
        if stop_after is not None and done_here >= stop_after:
            break
        g = len(records)
        started = time.perf_counter()
        genomes = np.asarray(es.ask())
        fitness, spent = evaluate(genomes, child(seed, 1, g))
        fitness = np.asarray(fitness, dtype=np.float64)
        es.tell(list(genomes), list(-fitness))
        evaluations += int(spent)
        best = int(np.argmax(fitness))
        best_so_far = max(best_so_far, float(fitness[best]))
        rec = Generation(
            generation=g,
            best=float(fitness[best]),
            median=float(np.median(fitness)),
            mean=float(fitness.mean()),
            std=float(fitness.std()),
            sigma=float(es.sigma),
            evaluations=evaluations,
            wall_s=time.perf_counter() - started,
            best_so_far=best_so_far,
            best_genome=genomes[best].tolist(),
        )
        records.append(rec)
        done_here += 1
        if ckpt is not None:
            ckpt.parent.mkdir(parents=True, exist_ok=True)
            _save(
                ckpt,
                {
                    "es": es,
                    "records": records,
                    "best_so_far": best_so_far,
                    "evaluations": evaluations,
                },
            )
        if on_generation is not None:
            on_generation(rec)
    return records


def records_columns(records: list[Generation]) -> dict[str, list]:
    """Column dict of generation records (for a pyarrow Table)."""
    cols: dict[str, list] = {}
    for rec in records:
        for key, value in asdict(rec).items():
            cols.setdefault(key, []).append(value)
    return cols
