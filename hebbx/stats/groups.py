"""Long-form data (a pyarrow Table, a dict of columns, a list of records) grouped as
{group: {member: values}}, the shape every family and grid analysis takes."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from hebbx.stats.samples import _as_sample

Grouped = dict[str, dict[str, np.ndarray]]


def _column(data: Any, name: str) -> list[Any]:
    if hasattr(data, "column_names") and hasattr(data, "column"):  # pyarrow.Table
        if name not in data.column_names:
            raise ValueError(f"missing column '{name}' (have: {', '.join(data.column_names)})")
        return list(data.column(name).to_pylist())
    if isinstance(data, Mapping):
        if name not in data:
            raise ValueError(f"missing column '{name}' (have: {', '.join(map(str, data))})")
        return list(data[name])
    if isinstance(data, Sequence) and not isinstance(data, str | bytes):
        try:
            return [row[name] for row in data]
        except KeyError as exc:
            raise ValueError(f"a record is missing key '{name}'") from exc
        except TypeError as exc:
            raise ValueError("records must be mappings (dicts)") from exc
    raise ValueError(
        f"unsupported data type {type(data).__name__}: pass a pyarrow Table, "
        "a dict of columns, a list of records or {condition: {method: values}}"
    )


def _is_grouped(data: Any) -> bool:
    return (
        isinstance(data, Mapping)
        and len(data) > 0
        and all(isinstance(v, Mapping) for v in data.values())
    )


def group_values(
    data: Any, *, group_col: str, member_col: str, value_col: str = "value"
) -> Grouped:
    """Long-form rows -> {group: {member: values}} with labels as str, first-seen order.

    ``data``: a pyarrow Table, a dict of equal-length columns, a list of record dicts, or an
    already grouped ``{group: {member: values}}`` mapping (passed through, labels str-ed).
    """
    if _is_grouped(data):
        return {
            str(g): {str(k): _as_sample(v, f"{g}/{k}") for k, v in inner.items()}
            for g, inner in data.items()
        }
    groups = _column(data, group_col)
    members = _column(data, member_col)
    values = _column(data, value_col)
    if not (len(groups) == len(members) == len(values)):
        raise ValueError(f"columns '{group_col}', '{member_col}', '{value_col}' differ in length")
    if not values:
        raise ValueError("no rows: the data is empty")
    collected: dict[str, dict[str, list[float]]] = {}
    for g, k, v in zip(groups, members, values, strict=True):
        if v is None:
            raise ValueError(f"{g}/{k}: missing value in column '{value_col}'")
        collected.setdefault(str(g), {}).setdefault(str(k), []).append(float(v))
    return {
        g: {k: _as_sample(v, f"{g}/{k}") for k, v in inner.items()}
        for g, inner in collected.items()
    }


def _ordered(requested: Sequence[Any] | None, seen: Iterable[str], what: str) -> tuple[str, ...]:
    seen_list = list(dict.fromkeys(seen))
    if requested is None:
        return tuple(seen_list)
    names = tuple(str(r) for r in requested)
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate {what} in the requested order: {names}")
    missing = [r for r in names if r not in seen_list]
    if missing:
        raise ValueError(f"{what} not in the data: {', '.join(missing)}")
    return names
