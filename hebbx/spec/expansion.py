"""Matrix x profile expansion: a spec's settings, a profile's overrides and every point of
the matrix -> one validated job config per point (a `Draft`), and the spec key that any
problem inside a config came from."""

from __future__ import annotations

import copy
import itertools
import json
import math
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hebbx.spec.errors import Problem, format_key
from hebbx.spec.models import DEFAULT_PROFILE, REPLICATE_AXIS, VARIANT_AXIS, Axis, Spec
from hebbx.spec.references import parse_ref_label
from hebbx.spec.schemas import schema_for, validate_from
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
    """A spec's drafts in one profile, as columns: the matrix's shape and one validated
    config per point of the non-replicate axes (a replicate axis sets nothing in the
    config, so its jobs share their point's dict; the runner hands each task a deep copy).
    Nothing is kept per job: a job's position is its index in mixed radix (first axis
    outermost, as itertools.product orders them), and a `Draft` is made when asked for."""

    def __init__(
        self, axes: tuple[Axis, ...], configs: dict[tuple[int, ...], dict], overrides: dict
    ) -> None:
        self.axes, self.configs, self.overrides = axes, configs, overrides
        self.shape = tuple(len(a.values) for a in axes)
        self.setting = tuple(not a.replicate for a in axes)
        self.drafts = _Drafts(self)

    def __len__(self) -> int:
        return math.prod(self.shape)

    def positions(self) -> Iterator[tuple[int, ...]]:
        """Every job's position, in job order."""
        return itertools.product(*map(range, self.shape))

    def position(self, index: int) -> tuple[int, ...]:
        out = []
        for n in reversed(self.shape):
            index, p = divmod(index, n)
            out.append(p)
        return tuple(reversed(out))

    def index_of(self, position: Sequence[int]) -> int:
        index = 0
        for n, p in zip(self.shape, position, strict=True):
            index = index * n + p
        return index

    def key(self, position: Sequence[int]) -> tuple[int, ...]:
        """The point of the non-replicate axes a position belongs to (its config's key)."""
        return tuple(itertools.compress(position, self.setting))

    def draft(self, index: int, config: dict | None = None) -> Draft:
        position = self.position(index)
        return Draft(
            index,
            position,
            tuple((a.name, a.labels[p]) for a, p in zip(self.axes, position, strict=True)),
            tuple(a.values[p] for a, p in zip(self.axes, position, strict=True)),
            self.configs[self.key(position)] if config is None else config,
        )


class _Drafts(Sequence[Draft]):
    def __init__(self, expanded: Expanded) -> None:
        self._expanded = expanded

    def __len__(self) -> int:
        return len(self._expanded)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        if not -len(self) <= i < len(self):
            raise IndexError(i)
        return self._expanded.draft(i % len(self))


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
    expanded = Expanded(axes, {}, overrides)
    # one config per point of the non-replicate axes, in job order (the first job of each
    # point is the one named in its errors)
    points = itertools.product(
        *(
            range(n) if setting else range(1)
            for n, setting in zip(expanded.shape, expanded.setting, strict=True)
        )
    )
    for position in points:
        config = copy.deepcopy(base)
        draft = expanded.draft(expanded.index_of(position), config)
        try:
            for axis, value in zip(axes, draft.values, strict=True):
                if not axis.replicate:
                    for path, v in axis.settings_of(value):
                        _set_path(config, path, v)
            config = validate_from(schema, config, spec.path.parent)
        except Problem as p:
            raise spec.error(origin_of(p.key, draft, axes, profile, overrides), p.message) from None
        expanded.configs[expanded.key(position)] = config
    return expanded
