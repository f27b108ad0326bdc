"""Job identity: the content address of a job (kind, canonical config, seed, store schema),
so an unchanged job is never run twice and a changed one never passes for the old one."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from typing import Any

from hebbx.store import SCHEMA_VERSION


def canonical_json(obj: Any) -> str:
    return json.dumps(
        obj, sort_keys=True, separators=(",", ":"), allow_nan=False, ensure_ascii=True
    )


def job_id(kind: str, config: Mapping[str, Any], entropy: int, spawn_key: Sequence[int]) -> str:
    """Content address of a job: its kind, canonical config, seed and the store schema."""
    identity = {
        "schema": SCHEMA_VERSION,
        "kind": kind,
        "config": config,
        "seed": {"entropy": entropy, "spawn_key": list(spawn_key)},
    }
    return hashlib.sha256(canonical_json(identity).encode()).hexdigest()[:20]


_INT = {int}


class JobIds:
    """`job_id` for many jobs that share one kind and config (replicates of one point):
    the canonical JSON of the identity up to its seed is hashed once, and each job only
    hashes its seed on a copy. The bytes hashed are exactly `job_id`'s: its keys sorted
    put "seed" last ("config" < "kind" < "schema" < "seed")."""

    def __init__(self, kind: str, config: Mapping[str, Any]) -> None:
        head = canonical_json({"config": config, "kind": kind, "schema": SCHEMA_VERSION})
        self._head = hashlib.sha256((head[:-1] + ',"seed":').encode())

    def __call__(self, entropy: int, spawn_key: Sequence[int]) -> str:
        if type(entropy) is int and set(map(type, spawn_key)) <= _INT:  # not bool: "true"
            keys = ",".join(map(str, spawn_key))
            seed = f'{{"entropy":{entropy},"spawn_key":[{keys}]}}}}'
        else:  # anything but plain ints: let json write it, as job_id does
            seed = canonical_json({"entropy": entropy, "spawn_key": list(spawn_key)}) + "}"
        h = self._head.copy()
        h.update(seed.encode())
        return h.hexdigest()[:20]
