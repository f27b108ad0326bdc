"""The config checks the swarm tasks (evolve, retest) share: a controller table, a world
table, the shorthands (``controller = "hebbian"``, ``world = "linear"``) and the trial
length behind their cost. Each raises hebbx.spec.Problem at the key it is about."""

from __future__ import annotations

import dataclasses
import re
from typing import Any

from hebbx import switching
from hebbx.control import KINDS, make_controller
from hebbx.control.registry import Controller
from hebbx.sim import ARENAS, WorldConfig, preset
from hebbx.sim.config import WORLD_PRESETS
from hebbx.spec.errors import Problem, short
from hebbx.spec.references import parse_reference
from hebbx.spec.schemas import message_key, typed_options
from hebbx.tasks.swarm import world_from, world_problem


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
    fields = {f.name: str(f.type) for f in dataclasses.fields(Controller) if f.name != "kind"}
    options = typed_options({k: v for k, v in value.items() if k != "kind"}, fields)
    try:
        make_controller(kind, **options)
    except TypeError as exc:
        bad = re.search(r"unexpected keyword argument '(\w+)'", str(exc))
        if bad:
            raise Problem((bad.group(1),), f"unknown option for controller kind {kind!r}") from None
        raise Problem((), f"{kind}: {exc}") from None
    except ValueError as exc:
        key, msg = message_key(str(exc), list(fields) + ["depth", "width", "hidden", "preset"])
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
    fields = {f.name: str(f.type) for f in dataclasses.fields(WorldConfig)}
    overrides = {k: v for k, v in value.items() if k not in ("arena", "preset")}
    for name in overrides:
        if name not in fields:
            raise Problem((name,), "not a WorldConfig field (see hebbx.sim.WorldConfig)")
    overrides = typed_options(overrides, fields)
    try:
        world = preset(arena, world_preset, **overrides)
    except (TypeError, ValueError) as exc:
        key, msg = message_key(str(exc).split("; ")[0], list(fields))
        raise Problem(key, msg) from None
    if (problem := world_problem(world)) is not None:
        raise Problem(("trial_s",), problem)
    named = {"arena": arena} if "preset" not in value else {"arena": arena, "preset": world_preset}
    return {**named, **overrides}


def n_steps(world: dict) -> int:
    return world_from(world).n_steps


def controller_shorthand(text: str) -> dict:
    return {"ref": text} if text.startswith(("best:", "run:")) else {"kind": text}


SHORTHANDS = {"controller": controller_shorthand, "world": lambda text: {"arena": text}}
