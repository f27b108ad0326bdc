"""Matrix x profile expansion: a spec's settings, a profile's overrides and every point of
the matrix -> one validated job config per point (a `Draft`), and the spec key that any
problem inside a config came from."""

from __future__ import annotations

import copy
import dataclasses
import itertools
import json
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hebbx.spec.errors import Problem, format_key
from hebbx.spec.models import DEFAULT_PROFILE, REPLICATE_AXIS, VARIANT_AXIS, Axis, Spec
from hebbx.spec.references import parse_ref_label
from hebbx.spec.schemas import schema_for
from hebbx.tasks import ConfigSchema

_SEGMENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def merge(base: Any, over: Any) -> Any:
    if isinstance(base, dict) and isinstance(over, dict):
        out = dict(base)
        for k, v in over.items():
            out[k] = merge(base.get(k), v) if k in base else copy.deepcopy(v)
        return out
    return copy.deepcopy(over)


def expand_shorthands(table: dict, shorthands: Mapping[str, Callable[[str], dict]]) -> dict:
    return {
        k: (shorthands[k](v) if k in shorthands and isinstance(v, str) else v)
        for k, v in table.items()
    }


def _label_of(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, int | float) and not isinstance(value, bool):
        return str(value)
    return json.dumps(value, separators=(",", ":"))


def _axis(name: str, raw: Any, origin: str, schema: ConfigSchema) -> Axis:
    key = (*origin.split("."), name)
    if name == REPLICATE_AXIS:
        if isinstance(raw, int) and not isinstance(raw, bool):
            if raw < 1:
                raise Problem(key, f"must be >= 1 (got {raw})")
            raw = list(range(raw))
        if (
            not isinstance(raw, list)
            or not raw
            or not all(isinstance(r, int) and not isinstance(r, bool) and r >= 0 for r in raw)
        ):
            raise Problem(key, "must be a count (run = 10) or a list of run numbers >= 0")
        if len(set(raw)) != len(raw):
            raise Problem(key, "has repeated run numbers")
        return Axis(name, tuple(raw), tuple(str(r) for r in raw), origin)
    if name == VARIANT_AXIS:
        return _variant_axis(raw, key, origin)
    if not all(_SEGMENT.match(seg) for seg in name.split(".")):
        raise Problem(key, "an axis is a dotted settings path like swarm_size or world.arena")
    if not isinstance(raw, list) or not raw:
        raise Problem(key, "must be a non-empty list of values")
    top = name.split(".")[0]
    values, labels = [], []
    for i, value in enumerate(raw):
        label = None
        if isinstance(value, dict) and "label" in value:
            label = value["label"]
            if not isinstance(label, str) or not label:
                raise Problem((*key, i, "label"), "must be a non-empty string")
            value = {k: v for k, v in value.items() if k != "label"}
        if "." not in name and top in schema.shorthands and isinstance(value, str):
            expanded = schema.shorthands[top](value)
            if label is None:
                label = parse_ref_label(expanded) or value
            value = expanded
        if label is None:
            if isinstance(value, dict):
                label = parse_ref_label(value) or value.get("kind") or value.get("arena")
                if not isinstance(label, str):
                    raise Problem((*key, i), "a table value needs a `label`")
            else:
                label = _label_of(value)
        if "/" in label:
            raise Problem((*key, i), f"label {label!r} may not contain '/'")
        if label in labels:
            raise Problem((*key, i), f"label {label!r} appears twice on this axis")
        values.append(value)
        labels.append(label)
    return Axis(name, tuple(values), tuple(labels), origin)


def _variant_axis(raw: Any, key: tuple, origin: str) -> Axis:
    if not isinstance(raw, list) or not raw:
        raise Problem(
            key, 'must be a non-empty list of tables {label = ..., "dotted.path" = value, ...}'
        )
    values, labels = [], []
    for i, value in enumerate(raw):
        if not isinstance(value, dict):
            raise Problem((*key, i), 'a variant is a table {label = ..., "path" = value}')
        label = value.get("label")
        if not isinstance(label, str) or not label or "/" in label:
            raise Problem((*key, i, "label"), "must be a non-empty string without '/'")
        if label in labels:
            raise Problem((*key, i), f"label {label!r} appears twice on this axis")
        settings = {k: v for k, v in value.items() if k != "label"}
        for path in settings:
            if not all(_SEGMENT.match(seg) for seg in path.split(".")):
                raise Problem((*key, i, path), "a variant key is a dotted settings path")
        values.append(settings)
        labels.append(label)
    return Axis(VARIANT_AXIS, tuple(values), tuple(labels), origin)


def _set_path(config: dict, path: tuple[str, ...], value: Any) -> None:
    node = config
    for part in path[:-1]:
        nxt = node.setdefault(part, {})
        if not isinstance(nxt, dict):
            raise Problem(path, f"cannot set inside {part!r}, which is not a table")
        node = nxt
    last = path[-1]
    node[last] = merge(node[last], value) if last in node else copy.deepcopy(value)


def _has_path(table: Any, path: Sequence[str | int]) -> bool:
    for part in path:
        if not isinstance(table, dict) or part not in table:
            return False
        table = table[part]
    return True


@dataclass(frozen=True)
class Draft:
    index: int
    position: tuple[int, ...]
    point: tuple[tuple[str, str], ...]
    values: tuple[Any, ...]
    config: dict


def origin_of(key: tuple, draft: Draft, axes: Sequence[Axis], profile: str, overrides: dict) -> str:
    """Which spec key a problem at config path ``key`` came from."""
    for axis, pos, value in zip(axes, draft.position, draft.values, strict=True):
        if axis.replicate:
            continue
        for p, v in axis.settings_of(value):
            inside = key[len(p) :]
            if key[: len(p)] == p and (not inside or _has_path(v, inside)):
                where = (axis.name, pos, ".".join(p)) if axis.variant else (axis.name, pos)
                return format_key((*axis.origin.split("."), *where, *inside))
    for n in range(len(key), 0, -1):
        if _has_path(overrides, key[:n]):
            return format_key(("profiles", profile, *key))
    return format_key(("settings", *key))


class Expanded:
    def __init__(self, axes: tuple[Axis, ...], drafts: list[Draft], overrides: dict) -> None:
        self.axes, self.drafts, self.overrides = axes, drafts, overrides


def expand(spec: Spec, profile: str) -> Expanded:
    """The drafts of ``spec`` in ``profile``. Computed once per spec and profile (load_spec
    checks every profile, load_specs orders by references, build_plan plans: the same
    expansion); nothing downstream changes a draft."""
    cache = spec.__dict__.setdefault("_expanded", {})
    if profile not in cache:
        cache[profile] = _expand(spec, profile)
    return cache[profile]


def _expand(spec: Spec, profile: str) -> Expanded:
    schema = schema_for(spec.kind)
    if profile == DEFAULT_PROFILE:
        overrides, matrix_over, origin = {}, {}, "matrix"
    elif profile in spec.profiles:
        overrides = dict(spec.profiles[profile])
        matrix_over = overrides.pop("matrix", {})
        origin = f"profiles.{profile}.matrix"
        if not isinstance(matrix_over, dict):
            raise spec.error(f"profiles.{profile}.matrix", "must be a table of axes")
        for name in matrix_over:
            if name not in spec.matrix:
                raise spec.error(
                    f"profiles.{profile}.matrix.{name}",
                    "not an axis of [matrix] (a profile can only re-value axes)",
                )
    else:
        raise spec.error(
            "profile", f"unknown profile {profile!r} (have: {', '.join(spec.profile_names)})"
        )
    try:
        axes = tuple(
            _axis(n, matrix_over.get(n, raw), origin if n in matrix_over else "matrix", schema)
            for n, raw in spec.matrix.items()
        )
    except Problem as p:
        raise spec.error(format_key(p.key), p.message) from None
    base = merge(
        expand_shorthands(spec.settings, schema.shorthands),
        expand_shorthands(overrides, schema.shorthands),
    )
    drafts = []
    index_ranges = [range(len(a.values)) for a in axes]
    # A replicate axis sets nothing in the config: the jobs of one point of the other axes
    # share one validated config (one dict, built and validated once; the runner hands
    # each task a deep copy of it).
    setting = [not a.replicate for a in axes]
    configs: dict[tuple[int, ...], dict] = {}
    # each axis' choices as (index, value, (axis, label)): a job's position, values and
    # point are then one zip of its choices
    choices = [
        [(i, a.values[i], (a.name, a.labels[i])) for i in r]
        for a, r in zip(axes, index_ranges, strict=True)
    ]
    for index, combo in enumerate(itertools.product(*choices)):
        position, values, point = zip(*combo, strict=True) if combo else ((), (), ())
        key = tuple(itertools.compress(position, setting))
        if key in configs:  # Draft(...) without the frozen dataclass's per-field setattr
            draft = object.__new__(Draft)
            draft.__dict__.update(
                index=index, position=position, point=point, values=values, config=configs[key]
            )
            drafts.append(draft)
            continue
        config = copy.deepcopy(base)
        draft = Draft(index, tuple(position), point, values, config)
        try:
            for axis, value in zip(axes, values, strict=True):
                if not axis.replicate:
                    for path, v in axis.settings_of(value):
                        _set_path(config, path, v)
            config = schema.validate(config)
        except Problem as p:
            raise spec.error(origin_of(p.key, draft, axes, profile, overrides), p.message) from None
        configs[key] = config
        drafts.append(dataclasses.replace(draft, config=config))
    return Expanded(axes, drafts, overrides)
