"""Task config schemas as the spec layer uses them (hebbx.tasks.register declares them),
plugin loading, and what a schema's validator is built from: a table validated by pydantic
against a config type, its errors at the key they are about."""

from __future__ import annotations

import importlib
import importlib.util
import json
import os
import sys
from collections.abc import Callable, Collection, Sequence
from contextvars import ContextVar
from pathlib import Path
from typing import Any

from pydantic import TypeAdapter, ValidationError

from hebbx.spec.errors import Problem, from_pydantic
from hebbx.spec.identity import canonical_json
from hebbx.tasks import SCHEMAS, TASKS, ConfigSchema, get_task, load_builtin

# Where a relative path in a config (a raster world's light_file) starts: the spec's folder
# while hebbx.spec.expansion checks the spec's configs, else the working directory.
CONFIG_DIR: ContextVar[Path] = ContextVar("config_dir", default=Path())
PLUGINS_ENV = "HEBBX_TASK_PLUGINS"  # comma-separated modules that register extra tasks
# The registry's schema half under the name plugins written for hebbx 0.1 fill in.
CONFIG_SCHEMAS = SCHEMAS


def validated(adapter: TypeAdapter, table: dict, fields: Collection[str] = ()) -> Any:
    """``table`` as the type behind ``adapter`` (a config dataclass or TypedDict), or a
    Problem at the key it is about. Validated from its JSON text in strict mode: types as
    written, with the JSON reading of a TOML value (ints widen to float fields, arrays fill
    tuple fields), never a string for a number or a bool for an int. ``fields``: the names
    the type's __post_init__ messages start with."""
    try:
        text = json.dumps(table)
    except (TypeError, ValueError) as exc:
        raise Problem((), f"not JSON-able: {exc}") from None
    try:
        return adapter.validate_json(text, strict=True)
    except ValidationError as exc:
        raise from_pydantic(exc, fields=fields) from None


def plain(value: Any) -> Any:
    """A validated value as a job config holds it (JSON types: tuples become lists)."""
    return json.loads(json.dumps(value))


def config_path(text: str) -> Path:
    """A path written in a config, absolute (a relative one from CONFIG_DIR)."""
    path = Path(text).expanduser()
    return (path if path.is_absolute() else CONFIG_DIR.get() / path).resolve()


def validate_from(schema: ConfigSchema, config: dict, folder: Path) -> dict:
    """``schema.validate(config)`` with the config's relative paths starting at ``folder``."""
    token = CONFIG_DIR.set(folder)
    try:
        return schema.validate(config)
    finally:
        CONFIG_DIR.reset(token)


def nested(key: str, check: Callable[[Any], dict], value: Any) -> dict:
    try:
        return check(value)
    except Problem as p:
        raise Problem((key, *p.key), p.message) from None


def env_plugins() -> tuple[str, ...]:
    return tuple(p.strip() for p in os.environ.get(PLUGINS_ENV, "").split(",") if p.strip())


def import_plugins(names: Sequence[str]) -> None:
    """Import each plugin: a module name, or ``module@folder`` for a module file in that
    folder (a plugin beside its spec, ``plugin_beside``), importable in every worker alike."""
    for name in names:
        module, _, folder = name.partition("@")
        if folder and folder not in sys.path:
            sys.path.append(folder)  # after the installed packages: they keep their names
        importlib.import_module(module)


def plugin_beside(name: str, spec_dir: Path) -> str:
    """``name``, or ``name@<spec_dir>`` where the module is not importable as installed but
    a file ``<name>.py`` lies beside the spec (so a plugin needs no PYTHONPATH)."""
    if importlib.util.find_spec(name.split(".")[0]) is not None:
        return name
    if (spec_dir / f"{name}.py").is_file():
        return f"{name}@{spec_dir.resolve()}"
    return name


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
