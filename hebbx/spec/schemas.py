"""Task config schemas as the spec layer uses them (hebbx.tasks.register declares them),
plugin loading, and the checks a schema's validator is built from: values against the
annotations of a dataclass, messages mapped back to the key they name."""

from __future__ import annotations

import importlib
import json
import math
import os
from collections.abc import Callable, Sequence
from typing import Any

from hebbx.spec.errors import Problem, short
from hebbx.spec.identity import canonical_json
from hebbx.tasks import SCHEMAS, TASKS, ConfigSchema, get_task, load_builtin

PLUGINS_ENV = "HEBBX_TASK_PLUGINS"  # comma-separated modules that register extra tasks
# The registry's schema half under the name plugins written for hebbx 0.1 fill in.
CONFIG_SCHEMAS = SCHEMAS


def _options(ann: str) -> list[str]:
    depth, parts, cur = 0, [], ""
    for ch in ann.replace(" ", ""):
        depth += ch == "["
        depth -= ch == "]"
        if ch == "|" and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    return parts + [cur]


def conform(ann: str, value: Any) -> tuple[bool, Any]:
    """Does ``value`` fit the annotation? Returns (ok, value with ints widened to floats)."""
    for opt in _options(ann):
        if opt == "None" and value is None:
            return True, None
        if opt == "bool" and isinstance(value, bool):
            return True, value
        if isinstance(value, bool):
            continue
        if opt == "float" and isinstance(value, int | float):
            return math.isfinite(value), float(value)
        if opt == "int" and isinstance(value, int):
            return True, value
        if opt == "str" and isinstance(value, str):
            return True, value
        if opt.startswith("tuple[") and isinstance(value, list | tuple):
            inner = opt[len("tuple[") : -1]
            elems = (
                [inner[:-4]] * len(value)
                if inner.endswith(",...")
                else _options(inner.replace(",", "|"))
            )
            if len(elems) != len(value):
                continue
            pairs = [conform(e, v) for e, v in zip(elems, value, strict=True)]
            if all(ok for ok, _ in pairs):
                return True, [v for _, v in pairs]
    return False, value


def typed_options(options: dict, fields: dict[str, str], key: tuple = ()) -> dict:
    out = {}
    for name, value in options.items():
        if name in fields:
            ok, value = conform(fields[name], value)
            if not ok:
                raise Problem(key + (name,), f"expected {fields[name]}, got {short(value)}")
        out[name] = value
    return out


def message_key(message: str, fields: Sequence[str]) -> tuple[tuple, str]:
    """'trial_s: must be > 0' -> (('trial_s',), 'must be > 0') when it names a field."""
    head, sep, rest = message.partition(": ")
    return ((head,), rest) if sep and head in fields else ((), message)


def nested(key: str, check: Callable[[Any], dict], value: Any) -> dict:
    try:
        return check(value)
    except Problem as p:
        raise Problem((key, *p.key), p.message) from None


def env_plugins() -> tuple[str, ...]:
    return tuple(p.strip() for p in os.environ.get(PLUGINS_ENV, "").split(",") if p.strip())


def import_plugins(names: Sequence[str]) -> None:
    for name in names:
        importlib.import_module(name)


def known_kinds() -> set[str]:
    return set(TASKS) | set(CONFIG_SCHEMAS)


def task_available(kind: str) -> bool:
    if kind in TASKS or kind in CONFIG_SCHEMAS:
        return True
    try:
        get_task(kind)
    except Exception:  # the real task modules may not import yet; then the kind is unknown
        return False
    return True


def _validate_plain(config: dict) -> dict:
    try:
        return json.loads(canonical_json(config))
    except (TypeError, ValueError) as exc:
        raise Problem((), f"not JSON-able: {exc}") from None


_PLAIN = ConfigSchema(_validate_plain)


def schema_for(kind: str) -> ConfigSchema:
    if kind not in CONFIG_SCHEMAS and kind not in TASKS:
        try:
            load_builtin()  # hebbx's own kinds register their schemas on import
        except ImportError:  # then the kind is reported unknown where it is named
            pass
    return CONFIG_SCHEMAS.get(kind, _PLAIN)
