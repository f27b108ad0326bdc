"""Damaged stored files, as the store's readers meet them, and how each is repaired.

A reader that meets an unreadable or missing file records a `Damage` (``Store.damaged``)
and, unless the store skips damage (``Store(root, skip_damaged=True)``), raises
`DamagedData` once the read is done: a table computed without that file would look right
and be wrong. `hebbx run SPEC --verify` is the repair: it moves the damaged files aside
and reruns their jobs (to the same numbers). Only the standard library here: the CLI
imports this at start-up to turn `DamagedData` into its lines and exit code 1.
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Damage:
    """One stored file a reader could not use: its path, what is wrong with it and the
    jobs whose data it holds (empty where no reader can tell: a damaged metadata part)."""

    path: Path
    problem: str  # "unreadable (<the reader's first line>)" or "missing"
    jobs: tuple[str, ...] = ()


class DamagedData(Exception):
    """Stored data that cannot be read: one line per damaged file, each naming the file,
    what is wrong and the command that repairs it (``lines``)."""

    def __init__(self, damage: Sequence[Damage], root: Path) -> None:
        self.damage = tuple(dict.fromkeys(damage))  # a file met twice is one line
        self.lines = [describe(d, root) for d in self.damage]
        super().__init__("\n".join(self.lines))


def first_line(exc: BaseException) -> str:
    """A reader's error in one line (pyarrow's run to several)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def describe(damage: Damage, root: Path) -> str:
    """'<path>: <problem>; repair: hebbx run <spec> --profile <p> --verify'."""
    return f"{damage.path}: {damage.problem}; repair: {repair_command(damage.path, root)}"


def repair_command(path: Path, root: Path) -> str:
    """The `hebbx run --verify` that rewrites the experiment holding ``path`` (a file under
    ROOT/EXPERIMENT/PROFILE/), with the spec path the experiment was last run from."""
    try:
        experiment, profile = Path(path).relative_to(root).parts[:2]
    except ValueError:  # not under the store (cannot happen for a reader's damage)
        return "hebbx run SPEC --verify"
    spec = _spec_path(Path(root) / experiment / profile)
    if spec is None or spec.startswith("<"):  # `hebbx evolve`'s one-job spec has no file
        spec = f"SPEC (the spec of experiment {experiment})"
    else:
        spec = shlex.quote(spec)
    words = [f"hebbx run {spec}", f"--profile {shlex.quote(profile)}"]
    if Path(root) != Path("results"):
        words.append(f"--results {shlex.quote(str(root))}")
    return " ".join([*words, "--verify"])


def _spec_path(exp_dir: Path) -> str | None:
    """plan.json's spec_path (the digest's copy first: plan.json may be the damaged file);
    None when neither can be read. Read here without the store: a repair hint must not
    itself raise for the damage it describes."""
    for name, keys in (("plan-digest.json", ("head", "spec_path")), ("plan.json", ("spec_path",))):
        try:
            value = json.loads((exp_dir / name).read_bytes())
            for key in keys:
                value = value[key]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if isinstance(value, str):
            return value
    return None


def left_out_note(damage: Iterable[Damage], root: Path) -> str | None:
    """What a read with skip_damaged says of the damage it left out, or None: how many
    jobs, and each file with its problem and repair."""
    damage = tuple(dict.fromkeys(damage))
    if not damage:
        return None
    jobs = {j for d in damage for j in d.jobs}
    unknown = sum(1 for d in damage if not d.jobs)
    count = f"{len(jobs)} job{'s' * (len(jobs) != 1)}"
    if unknown:
        count += f" and those of {unknown} damaged metadata part{'s' * (unknown != 1)}"
    return f"{count} left out (--skip-damaged): " + "; ".join(describe(d, root) for d in damage)
