"""A raster world's job: its id holds the file's SHA-256 (not its place), its sources say
where the file is, and the task finds the file there."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from hebbx.runner import JobPayload, execute_job
from hebbx.spec import build_plan, load_spec
from hebbx.spec.errors import SpecError

SPEC = """
[experiment]
name = "arena"
kind = "evolve"
seed = 3
[settings]
controller = "hebbian"
population = 3
generations = 1
repeats = 1
swarm_size = 4
world = {{arena = "circular", light_map = "raster", light_file = "{path}", trial_s = 2.0{extra}}}
[matrix]
run = 2
"""


def _plan(folder, path: str):
    spec_path = folder / "arena.toml"
    spec_path.write_text(SPEC.format(path=path, extra=""))
    return build_plan(load_spec(spec_path))


@pytest.fixture
def place(tmp_path):
    (tmp_path / "maps").mkdir()
    np.save(tmp_path / "maps" / "a.npy", np.linspace(0, 255, 36).reshape(6, 6))
    return tmp_path


def test_the_job_holds_the_content_and_its_sources_the_place(place):
    plan = _plan(place, "maps/a.npy")  # relative to the spec's folder
    job = plan.jobs[0]
    sha = hashlib.sha256((place / "maps" / "a.npy").read_bytes()).hexdigest()
    assert job.config["world"] == {
        "arena": "circular",
        "light_map": "raster",
        "light_sha256": sha,
        "trial_s": 2.0,
    }
    assert job.sources == {"light_file": str((place / "maps" / "a.npy").resolve())}


def test_moving_the_file_keeps_the_ids_and_editing_it_makes_new_ones(place):
    ids = _plan(place, "maps/a.npy").ids
    (place / "maps" / "a.npy").rename(place / "b.npy")
    assert _plan(place, "b.npy").ids == ids
    assert _plan(place, str(place / "b.npy")).ids == ids  # absolute or relative alike
    np.save(place / "b.npy", np.linspace(0, 254, 36).reshape(6, 6))
    edited = _plan(place, "b.npy").ids
    assert not set(edited) & set(ids)


def test_a_pinned_hash_that_the_file_no_longer_has_is_a_spec_error(place):
    sha = hashlib.sha256((place / "maps" / "a.npy").read_bytes()).hexdigest()
    pinned = SPEC.format(path="maps/a.npy", extra=f', light_sha256 = "{sha}"')
    (place / "arena.toml").write_text(pinned)
    pinned_ids = build_plan(load_spec(place / "arena.toml")).ids
    assert pinned_ids == _plan(place, "maps/a.npy").ids  # a pin is a check, not identity
    (place / "arena.toml").write_text(pinned)
    np.save(place / "maps" / "a.npy", np.zeros((6, 6)))
    with pytest.raises(SpecError, match="the file changed since it was pinned") as info:
        load_spec(place / "arena.toml")
    assert "\n" not in str(info.value)


def test_the_task_reads_the_file_from_its_sources(place, tmp_path):
    job = _plan(place, "maps/a.npy").jobs[0]

    def payload(name: str, **sources) -> JobPayload:
        # each run its own checkpoints: an evolution resumes from any it finds
        return JobPayload(
            job.id,
            job.kind,
            job.config,
            job.entropy,
            job.spawn_key,
            str(tmp_path / name),
            (),
            0,
            **sources,
        )

    ran = execute_job(payload("first", sources=job.sources))
    assert ran.status == "ok", ran.error
    best = ran.tables["generations"].column("best").to_pylist()[0]
    # without its sources the job cannot know where its map is: a clear failure, not 0 light
    blind = execute_job(payload("blind"))
    assert blind.status == "failed" and "give the file" in blind.error
    # the same job run again from its stored form (what verify_store does) gives the same
    again = execute_job(payload("again", sources=json.loads(json.dumps(job.sources))))
    assert again.tables["generations"].column("best").to_pylist()[0] == best
