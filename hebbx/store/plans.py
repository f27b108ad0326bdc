"""plan.json and plan-digest.json: writing the plan of an experiment, telling cheaply
whether it changed (its digest), and reading it whole or without the jobs' configs."""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hebbx.store.files import write_json_atomic
from hebbx.store.layout import PLAN_DIGEST_FILE, PLAN_FILE


class PlanJobs(Sequence[dict[str, Any]]):
    """plan.json's jobs less their configs, from plan-digest.json's columns (``ids``,
    ``index``, ``positions``, which column-wise readers use as they are); each job's
    dict ({id, index, position, point}) is made when asked for."""

    def __init__(self, axes: list[dict], ids: list, index: list, positions: list) -> None:
        self._names = [a["name"] for a in axes]
        self._labels = [a["labels"] for a in axes]
        self.ids, self.index, self.positions = ids, index, positions

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        pos = self.positions[i]
        point = {a: ls[p] for a, ls, p in zip(self._names, self._labels, pos, strict=True)}
        return {"id": self.ids[i], "index": self.index[i], "position": pos, "point": point}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sequence) and list(self) == list(other)


_PLAN_JOB_KEYS = {"id", "index", "position", "point", "config"}
# 2: the jobs hashed as columns (ids, indexes, positions), a point only where the axes'
# labels at its position do not give it; 1 (no "version"): the manifest's canonical JSON
PLAN_DIGEST_VERSION = 2


def plan_digest(
    head: Mapping[str, Any],
    ids: list[str],
    index: list[int],
    positions: list[list[int]],
    extra: list[list[Any]],
) -> str | None:
    """sha256 of a plan: its non-job keys (``head``, canonical JSON), then its jobs as
    columns: ids, indexes, positions, and ``extra``, [i, point, config] for each job whose
    point is not the axes' labels at its position or that has no id (a job with an id
    stands for its config: the id is its content address). None when JSON cannot hold it
    exactly (NaN). Columns, because 100 000 jobs as JSON rows cost 0.7 s to hash."""
    try:
        h = hashlib.sha256(
            json.dumps(
                [head, extra], sort_keys=True, separators=(",", ":"), allow_nan=False
            ).encode()
        )
        h.update(b"\0ids\0" + "\n".join(ids).encode())
        h.update(b"\0index\0" + np.asarray(index, np.int64).tobytes())
        lengths = np.fromiter(map(len, positions), np.int64, len(positions))
        flat = np.fromiter(itertools.chain.from_iterable(positions), np.int64, int(lengths.sum()))
        h.update(b"\0positions\0" + lengths.tobytes() + flat.tobytes())
    except (TypeError, ValueError, OverflowError):
        return None
    return h.hexdigest()


def manifest_digest(manifest: Mapping[str, Any]) -> str | None:
    """plan_digest of a manifest (plan.json's content); None for one of another shape."""
    try:
        jobs = manifest["jobs"]
        head = {k: v for k, v in manifest.items() if k != "jobs"}
        labels = [a["labels"] for a in head.get("axes") or []]
        names = [a["name"] for a in head.get("axes") or []]
        ids, index, positions, extra = [], [], [], []
        for i, j in enumerate(jobs):
            if j.keys() != _PLAN_JOB_KEYS:
                return None
            position = j["position"]
            ids.append(j["id"])
            index.append(j["index"])
            positions.append(position)
            derived = len(position) == len(labels) and all(
                type(p) is int and 0 <= p < len(ls) for p, ls in zip(position, labels, strict=True)
            )
            if derived:
                derived = j["point"] == {
                    n: ls[p] for n, ls, p in zip(names, labels, position, strict=True)
                }
            if not derived or not j["id"]:
                extra.append([i, j["point"], None if j["id"] else j["config"]])
    except (TypeError, KeyError, AttributeError):
        return None
    return plan_digest(head, ids, index, positions, extra)


class PlanFiles:
    """Store mixin: plan.json and its digest."""

    def write_plan(
        self,
        experiment: str,
        profile: str,
        manifest: Mapping[str, Any],
        digest: str | None = None,
    ) -> None:
        """plan.json, then plan-digest.json: the manifest's plan_digest (``digest``, when
        the caller has it already) and the inode, size and mtime of the plan.json it
        belongs to (see plan_unchanged)."""
        path = self.exp_dir(experiment, profile) / PLAN_FILE
        write_json_atomic(path, dict(manifest))
        self._write_plan_digest(path, manifest, digest)

    def _write_plan_digest(
        self, path: Path, manifest: Mapping[str, Any], digest: str | None = None
    ) -> None:
        digest = digest or manifest_digest(manifest)
        if digest is not None:
            st = path.stat()
            write_json_atomic(
                path.with_name(PLAN_DIGEST_FILE),
                {
                    "version": PLAN_DIGEST_VERSION,
                    "sha256": digest,
                    "plan": [st.st_ino, st.st_size, st.st_mtime_ns],
                    "kind": manifest.get("kind"),
                    "ids": [j["id"] for j in manifest["jobs"]],
                    # the rest of plan.json but the configs, for read_plan(configs=False)
                    "head": {k: v for k, v in manifest.items() if k != "jobs"},
                    "index": [j["index"] for j in manifest["jobs"]],
                    "positions": [j["position"] for j in manifest["jobs"]],
                },
            )

    def _plan_digest(self, experiment: str, profile: str) -> dict[str, Any] | None:
        """plan-digest.json while it describes plan.json as it is now, else None."""
        path = self.exp_dir(experiment, profile) / PLAN_FILE
        try:
            st = path.stat()
            digest = path.with_name(PLAN_DIGEST_FILE)
            dst = digest.stat()
            key = (st.st_ino, st.st_size, st.st_mtime_ns, dst.st_ino, dst.st_size, dst.st_mtime_ns)
            cached = self._digests.get(digest)
            if cached is not None and cached[0] == key:  # parsed once per Store
                saved = cached[1]
            else:
                saved = json.loads(digest.read_text())
                self._digests[digest] = (key, saved)
            if saved["plan"] == [st.st_ino, st.st_size, st.st_mtime_ns]:
                # an older hebbx's digest hashes otherwise: compare in full once (the
                # ids it keeps are still right)
                return (
                    saved
                    if saved.get("version") == PLAN_DIGEST_VERSION
                    else dict(saved, sha256=None)
                )
        except (OSError, ValueError, TypeError, KeyError):
            pass
        return None

    def plan_unchanged(
        self,
        experiment: str,
        profile: str,
        manifest: Mapping[str, Any] | Callable[[], Mapping[str, Any]],
        digest: str | None = None,
    ) -> bool:
        """Whether plan.json holds ``manifest`` (compared as JSON): by the digest that
        write_plan left beside it when that still describes plan.json (same inode, size and
        mtime: a plan.json written by anything else has none that matches), else by reading
        it (and then the digest is noted, where the store is writable). ``digest``: the
        manifest's plan_digest, when the caller has it; then ``manifest`` may be a function
        that makes it, called only for the comparison in full."""
        saved = self._plan_digest(experiment, profile)
        if saved is not None and saved.get("sha256") is not None:
            if digest is None:
                digest = manifest_digest(manifest() if callable(manifest) else manifest)
            return digest is not None and saved["sha256"] == digest
        manifest = manifest() if callable(manifest) else manifest
        if self.read_plan(experiment, profile) != json.loads(json.dumps(manifest)):
            return False
        with contextlib.suppress(OSError):  # a read-only store: compared in full each time
            self._write_plan_digest(self.exp_dir(experiment, profile) / PLAN_FILE, manifest, digest)
        return True

    def plan_ids(self, experiment: str, profile: str) -> tuple[str | None, list[str]] | None:
        """(kind, job ids in plan order) of plan.json, None without one: from
        plan-digest.json while it matches plan.json (a 20th of its size), else parsed."""
        saved = self._plan_digest(experiment, profile)
        if saved is not None and isinstance(saved.get("ids"), list):
            return saved.get("kind"), saved["ids"]
        plan = self.read_plan(experiment, profile)
        return None if plan is None else (plan.get("kind"), [j["id"] for j in plan["jobs"]])

    def read_plan(
        self, experiment: str, profile: str, configs: bool = True
    ) -> dict[str, Any] | None:
        """plan.json parsed, or None. Parsed once per Store while the file is unchanged
        (same inode, size and mtime): callers must not modify what it returns.

        ``configs=False``: the jobs may come without their "config" (id, index, position
        and point only), made from plan-digest.json's columns while it matches plan.json:
        a twentieth of plan.json to parse (1.2 s at 100 000 jobs)."""
        if not configs:
            light = self._plan_without_configs(experiment, profile)
            if light is not None:
                return light
        path = self.exp_dir(experiment, profile) / PLAN_FILE
        try:
            st = path.stat()
            key = (st.st_ino, st.st_size, st.st_mtime_ns)
            cached = self._plans.get(path)
            if cached is not None and cached[0] == key:
                return cached[1]
            plan = json.loads(path.read_bytes())
            st = path.stat()
            if (st.st_ino, st.st_size, st.st_mtime_ns) == key:
                self._plans[path] = (key, plan)
            return plan
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            self._report(path, exc)
            self._refuse(len(self.damaged) - 1)
            return None

    def _plan_without_configs(self, experiment: str, profile: str) -> dict[str, Any] | None:
        saved = self._plan_digest(experiment, profile)
        try:
            head, ids, index, positions = (
                saved["head"],
                saved["ids"],
                saved["index"],
                saved["positions"],
            )
            if not len(ids) == len(index) == len(positions):
                return None
            jobs = PlanJobs(head["axes"], ids, index, positions)
        except (TypeError, KeyError, IndexError, ValueError):  # no digest, or an older one
            return None
        return {**head, "jobs": jobs}

    def planned_ids(self, experiment: str, profile: str) -> set[str] | None:
        found = self.plan_ids(experiment, profile)
        return None if found is None else set(found[1])
