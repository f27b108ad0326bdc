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
