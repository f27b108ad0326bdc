"""The spec path a store records: relative to the git work tree that holds the spec, so that
plan.json, job metadata and repair hints name it the same from any clone or checkout."""

import shutil
from pathlib import Path

from hebbx.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
EVOLUTION = ROOT / "experiments" / "evolution.toml"


def _copy_into(tree: Path) -> Path:
    spec = tree / "experiments" / "evolution.toml"
    spec.parent.mkdir(parents=True)
    shutil.copy(EVOLUTION, spec)
    return spec


def test_a_spec_in_a_work_tree_is_recorded_relative_to_it(tmp_path: Path):
    clone = tmp_path / "clone"
    (clone / ".git").mkdir(parents=True)  # a clone's repository directory
    spec = _copy_into(clone)
    assert load_spec(spec).recorded_path == "experiments/evolution.toml"
    linked = tmp_path / "linked"
    linked.mkdir()
    (linked / ".git").write_text("gitdir: /elsewhere/.git/worktrees/linked\n")  # a worktree
    assert load_spec(_copy_into(linked)).recorded_path == "experiments/evolution.toml"


def test_a_spec_outside_any_work_tree_is_recorded_as_given(tmp_path: Path):
    spec = _copy_into(tmp_path / "loose")
    assert load_spec(spec).recorded_path == str(spec)


def test_the_plan_and_the_store_record_it(tmp_path: Path):
    from hebbx.spec import build_plan

    clone = tmp_path / "clone"
    (clone / ".git").mkdir(parents=True)
    plan = build_plan(load_spec(_copy_into(clone)), "ci", strict=False)
    assert plan.manifest()["spec_path"] == "experiments/evolution.toml"
