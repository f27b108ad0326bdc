"""Spec errors: every problem is one line ``file: key: problem``.

A check deep inside some table raises `Problem(key path, message)`; the spec layer adds the
file and the path of the key in the spec it came from and raises a `SpecError`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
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


def from_pydantic(exc: ValidationError, prefix: tuple[str | int, ...] = ()) -> Problem:
    err = exc.errors()[0]
    kind, msg = err["type"], err["msg"]
    if kind == "extra_forbidden":
        msg = "unknown key"
    elif kind == "missing":
        msg = "required key is missing"
    elif kind in _BOUNDS:
        op, name = _BOUNDS[kind]
        msg = f"must be {op} {err['ctx'][name]} (got {short(err['input'])})"
    elif kind == "string_pattern_mismatch":
        msg = f"must be a plain name of letters, digits, _ and - (got {short(err['input'])})"
    else:
        msg = msg.removeprefix("Value error, ")
        msg = msg[:1].lower() + msg[1:]
        if "input" in err and not kind.startswith("value_error"):
            msg += f" (got {short(err['input'])})"
    return Problem(prefix + tuple(err["loc"]), msg)
