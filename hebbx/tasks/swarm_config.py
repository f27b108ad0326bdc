"""The config checks the swarm tasks (evolve, retest) share: a controller table, a world
table, the shorthands (``controller = "hebbian"``, ``world = "linear"``) and the trial
length behind their cost. Each raises hebbx.spec.Problem at the key it is about.

Types are checked by pydantic against the config types themselves: a world table against
WorldConfig, a controller table against the options its kind's factory takes (the
Controller fields and the factories' own parameters, with their annotations); then the
dataclasses' own checks (__post_init__) name the key."""

from __future__ import annotations

import dataclasses
import inspect
import typing
from functools import cache
from typing import Any

from pydantic import TypeAdapter, with_config
from typing_extensions import TypedDict

from hebbx.control import KINDS, make_controller
from hebbx.control.registry import Controller
from hebbx.core import switching
from hebbx.sim import ARENAS, WorldConfig, raster
from hebbx.sim.config import ARENA_PRESETS, START_PRESETS, WORLD_PRESETS
from hebbx.spec.errors import Problem, field_problem, short
from hebbx.spec.references import parse_reference
from hebbx.spec.schemas import config_path, plain, validated
from hebbx.tasks.swarm import world_from, world_problem

WORLD_FIELDS = tuple(f.name for f in dataclasses.fields(WorldConfig))
CONTROLLER_FIELDS = tuple(f.name for f in dataclasses.fields(Controller) if f.name != "kind")
_FACTORIES = (*KINDS.values(), make_controller)


@cache
def _world_adapter() -> TypeAdapter:
    return TypeAdapter(WorldConfig)


def _factory_options(factory) -> dict[str, Any]:
    """A factory's named options with their annotations (``**opts`` go to Controller)."""
    hints = typing.get_type_hints(factory)
    return {
        name: hints[name]
        for name, param in inspect.signature(factory).parameters.items()
        if param.kind is param.POSITIONAL_OR_KEYWORD and name != "kind" and name in hints
    }


@cache
def _controller_options_adapter() -> TypeAdapter:
    """Every option any controller kind takes, typed as its dataclass field or factory
    parameter says; which kind takes which is options_of's."""
    types = {
        name: hint
        for name, hint in typing.get_type_hints(Controller).items()
        if name in CONTROLLER_FIELDS
    }
    for factory in _FACTORIES:
        types.update(_factory_options(factory))
    options = TypedDict("ControllerOptions", types, total=False)
    return TypeAdapter(with_config({"extra": "forbid", "allow_inf_nan": False})(options))


def options_of(kind: str) -> set[str]:
    """The option names ``make_controller(kind, ...)`` takes."""
    factory = KINDS[kind]
    names = {*_factory_options(factory), *_factory_options(make_controller)}
    takes_fields = any(
        p.kind is p.VAR_KEYWORD for p in inspect.signature(factory).parameters.values()
    )
    return names | set(CONTROLLER_FIELDS) if takes_fields else names


def check_controller(value: Any, allow_ref: bool) -> dict:
    if not isinstance(value, dict):
        raise Problem((), "must be a controller kind name or a table with `kind`")
    table_ref = value.get("switch_probs")
    if isinstance(table_ref, str):  # 'from:ratios', resolved against the store at plan time
        if not allow_ref:
            raise Problem(
                ("switch_probs",), "a switch table reference is only allowed in retest specs"
            )
        try:
            switching.parse(table_ref)
        except switching.SwitchTableError as exc:
            raise Problem(("switch_probs",), str(exc)) from None
        checked = check_controller(
            {k: v for k, v in value.items() if k != "switch_probs"}, allow_ref
        )
        return {**checked, "switch_probs": table_ref}
    if "ref" in value:
        if not allow_ref:
            raise Problem(("ref",), "controller references are only allowed in retest specs")
        if "kind" in value:
            raise Problem(("kind",), "give either `kind` or `ref`, not both")
        if not isinstance(value["ref"], str):
            raise Problem(("ref",), "must be a string like 'best:evolution/hebbian'")
        parse_reference(value["ref"])
        return dict(value)
    kind = value.get("kind")
    if kind is None:
        raise Problem(("kind",), "required key is missing")
    if not isinstance(kind, str) or kind not in KINDS:
        raise Problem(
            ("kind",), f"unknown controller kind {short(kind)} (known: {', '.join(sorted(KINDS))})"
        )
    options = {k: v for k, v in value.items() if k != "kind"}
    for name in options:
        if name not in options_of(kind):
            raise Problem((name,), f"unknown option for controller kind {kind!r}")
    options = plain(validated(_controller_options_adapter(), options))
    try:
        make_controller(kind, **options)
    except TypeError as exc:  # an option the kind sets itself (e.g. a reservoir's sizes)
        raise Problem((), f"{kind}: {exc}") from None
    except ValueError as exc:
        key, msg = field_problem(str(exc), options_of(kind))
        raise Problem(key, msg) from None
    return {"kind": kind, **options}


def controller_genome_size(controller: dict) -> int:
    options = {
        k: v
        for k, v in controller.items()
        if k != "kind" and not (k == "switch_probs" and isinstance(v, str))
    }  # a table, not yet read
    return make_controller(controller["kind"], **options).genome_size


def check_world(value: Any) -> dict:
    if not isinstance(value, dict):
        raise Problem((), "must be an arena name or a table with `arena`")
    arena = value.get("arena", "circular")
    if not isinstance(arena, str) or arena not in ARENAS:
        raise Problem(("arena",), f"unknown arena {short(arena)} (known: {', '.join(ARENAS)})")
    world_preset = value.get("preset", "paper-text")
    if not isinstance(world_preset, str) or world_preset not in WORLD_PRESETS:
        raise Problem(
            ("preset",), f"unknown preset {short(world_preset)} (known: {', '.join(WORLD_PRESETS)})"
        )
    start = value.get("start", "fixed")
    if not isinstance(start, str) or start not in START_PRESETS:
        raise Problem(
            ("start",), f"unknown start {short(start)} (known: {', '.join(START_PRESETS)})"
        )
    overrides = {k: v for k, v in value.items() if k not in ("arena", "preset", "start")}
    for name in overrides:
        if name not in WORLD_FIELDS:
            raise Problem((name,), "not a WorldConfig field (see hebbx.sim.WorldConfig)")
    # A named start is stored as the fields it sets, so a job's identity is its world's
    # fields, not what a name means today; the spec's own overrides still win.
    overrides = {**START_PRESETS[start], **overrides}
    # the arena under its preset, then the overrides: hebbx.sim.preset's order
    table = {**WORLD_PRESETS[world_preset], **ARENA_PRESETS[arena], **overrides}
    world = validated(_world_adapter(), table, WORLD_FIELDS)
    if (problem := world_problem(world)) is not None:
        raise Problem(("trial_s",), problem)
    named = {"arena": arena} if "preset" not in value else {"arena": arena, "preset": world_preset}
    keys = list(overrides)
    if world.light_map == "raster":
        world = _raster_read(world)
        keys += [k for k in ("light_file", "light_sha256") if k not in overrides]
    return {**named, **plain({name: getattr(world, name) for name in keys})}


def _raster_read(world: WorldConfig) -> WorldConfig:
    """A raster world with its file read and checked: the path absolute (a relative one
    from the spec's folder), the SHA-256 of its bytes (which must be a pinned one's)."""
    if world.light_file is None:
        raise Problem(("light_file",), "required with light_map = 'raster' (.mat, .npy, .png)")
    path = config_path(world.light_file)
    try:
        array, sha = raster.read(path)
        raster.cells_per_metre(array.shape, world.arena_size, world.light_cell)
    except raster.RasterError as exc:
        raise Problem(("light_file",), str(exc)) from None
    except ValueError as exc:  # the shape does not fit the arena
        raise Problem(("light_file",), f"{path}: {exc}") from None
    if world.light_sha256 not in (None, sha):
        raise Problem(
            ("light_sha256",),
            f"{path} has SHA-256 {sha}, not this one: the file changed since it was pinned",
        )
    return world.replace(light_file=str(path), light_sha256=sha)


def locate_world_file(config: dict) -> tuple[dict, dict]:
    """ConfigSchema.locate of the swarm tasks: a raster world's file leaves the config (its
    SHA-256 stays) for the job's sources, where world_from finds it."""
    world = config.get("world")
    if not isinstance(world, dict) or "light_file" not in world:
        return config, {}
    kept = {k: v for k, v in world.items() if k != "light_file"}
    return {**config, "world": kept}, {"light_file": world["light_file"]}


def n_steps(world: dict) -> int:
    return world_from(world).n_steps


def controller_shorthand(text: str) -> dict:
    return {"ref": text} if text.startswith(("best:", "run:")) else {"kind": text}


SHORTHANDS = {"controller": controller_shorthand, "world": lambda text: {"arena": text}}
