"""Spec errors: every problem is one line ``file: key: problem``.

A check deep inside some table raises `Problem(key path, message)`; the spec layer adds the
file and the path of the key in the spec it came from and raises a `SpecError`.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Sequence
from typing import Any

from pydantic import ValidationError


class SpecError(ValueError):
    """A spec problem, printed as one line: ``file: key: problem``."""

    def __init__(self, file: str | os.PathLike[str], key: str, problem: str) -> None:
        self.file, self.key, self.problem = str(file), key, problem
        super().__init__(f"{self.file}: {key}: {problem}")


class Problem(Exception):
    """A problem at a key path inside some table; turned into a SpecError at the boundary."""

    def __init__(self, key: tuple[str | int, ...], message: str) -> None:
        super().__init__(message)
        self.key, self.message = key, message


# The name plugins written for hebbx 0.1 raise (docs/spec-format.md said so then).
_Problem = Problem


def format_key(key: Sequence[str | int]) -> str:
    out = ""
    for part in key:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


_BOUNDS = {
    "greater_than_equal": (">=", "ge"),
    "greater_than": (">", "gt"),
    "less_than_equal": ("<=", "le"),
    "less_than": ("<", "lt"),
}


def field_problem(message: str, fields: Collection[str]) -> tuple[tuple[str, ...], str]:
    """A dataclass's __post_init__ names the field first ('trial_s: must be > 0; spawn_box:
    ...'): its first problem at that field's key; a message naming no field stays whole."""
    first = message.split("; ")[0]
    head, sep, rest = first.partition(": ")
    return ((head,), rest) if sep and head in fields else ((), message)


def from_pydantic(
    exc: ValidationError, prefix: tuple[str | int, ...] = (), fields: Collection[str] = ()
) -> Problem:
    """The first error of a pydantic validation as a Problem at its key; ``fields``: a
    dataclass's field names, which its __post_init__ messages start with (field_problem)."""
    err = exc.errors()[0]
    kind, msg, loc = err["type"], err["msg"], tuple(err["loc"])
    if kind in ("extra_forbidden", "unexpected_keyword_argument"):
        msg = f"unknown key (known: {', '.join(sorted(fields))})" if fields else "unknown key"
    elif kind == "missing":
        msg = "required key is missing"
    elif kind in _BOUNDS:
        op, name = _BOUNDS[kind]
        msg = f"must be {op} {err['ctx'][name]} (got {short(err['input'])})"
    elif kind == "string_pattern_mismatch":
        msg = f"must be a plain name of letters, digits, _ and - (got {short(err['input'])})"
    elif kind == "value_error" and not loc and fields:
        loc, msg = field_problem(msg.removeprefix("Value error, "), fields)
    else:
        msg = msg.removeprefix("Value error, ")
        msg = msg[:1].lower() + msg[1:]
        if "input" in err and not kind.startswith("value_error"):
            msg += f" (got {short(err['input'])})"
    return Problem(prefix + loc, msg)
