"""Reading a spec file: TOML -> the strict file model -> a `Spec`, every profile expanded
once so that any problem is reported at load time, before a store is touched."""

from __future__ import annotations

import hashlib
import os
import re
import tomllib
from pathlib import Path

from pydantic import ValidationError

from hebbx.spec.errors import SpecError, format_key, from_pydantic
from hebbx.spec.expansion import expand
from hebbx.spec.models import DEFAULT_PROFILE, NAME_PATTERN, Spec, SpecModel
from hebbx.spec.schemas import (
    PLUGINS_ENV,
    env_plugins,
    import_plugins,
    known_kinds,
    plugin_beside,
    task_available,
)


def load_spec(path: str | os.PathLike[str]) -> Spec:
    """Read and fully validate a spec (every profile), without touching any store."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SpecError(path, "file", exc.strerror or str(exc)) from None
    try:
        raw = tomllib.loads(data.decode("utf-8-sig"))  # a BOM (Windows editors) is fine
    except UnicodeDecodeError:
        raise SpecError(path, "file", "not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(path, "toml", str(exc)) from None
    return spec_from_table(raw, path, hashlib.sha256(data).hexdigest())


def spec_from_table(raw: dict, path: Path, spec_hash: str) -> Spec:
    """A spec from its parsed TOML table (`hebbx evolve` builds one in memory); ``path``
    names it in error messages."""
    try:
        model = SpecModel.model_validate(raw)
    except ValidationError as exc:
        p = from_pydantic(exc)
        raise SpecError(path, format_key(p.key), p.message) from None
    exp = model.experiment
    plugins = tuple(plugin_beside(name, Path(path).parent) for name in exp.plugins) + env_plugins()
    for i, name in enumerate(plugins):
        try:
            import_plugins([name])
        except Exception as exc:  # any import failure is the spec's problem to report
            key = f"experiment.plugins[{i}]" if i < len(exp.plugins) else PLUGINS_ENV
            raise SpecError(path, key, f"cannot import {name!r}: {exc}") from None
    if not task_available(exp.kind):
        raise SpecError(
            path,
            "experiment.kind",
            f"unknown task kind {exp.kind!r} (known: {', '.join(sorted(known_kinds()))})",
        )
    for name in model.profiles:
        if not re.match(NAME_PATTERN, name) or name == DEFAULT_PROFILE:
            raise SpecError(
                path,
                f"profiles.{name}",
                f"profile names are plain words and {DEFAULT_PROFILE!r} is the spec itself",
            )
    names = [a.name for a in model.analysis]
    if len(set(names)) != len(names):
        raise SpecError(path, "analysis", "two analyses share a name")
    spec = Spec(
        path=path,
        name=exp.name,
        kind=exp.kind,
        seed=exp.seed,
        description=exp.description,
        plugins=plugins,
        settings=model.settings,
        matrix=model.matrix,
        profiles=model.profiles,
        analyses=tuple(model.analysis),
        spec_hash=spec_hash,
        timeout_s=exp.timeout_s,
    )
    for profile in spec.profile_names:
        expand(spec, profile)
    return spec
