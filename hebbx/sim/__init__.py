"""The swarm world: light maps, kinematics, collisions, sensors (METHOD.md sections 1-2).

The world's names (compiled kernels, numba) are imported when first asked for, so that
checking a world table (hebbx.sim.config) does not import numba."""

from hebbx.sim.config import ARENAS, WorldConfig, preset

__all__ = [
    "ARENAS",
    "Recording",
    "SwarmState",
    "WorldConfig",
    "preset",
    "reset",
    "rollout",
    "spawn",
    "step",
]
_WORLD = frozenset({"Recording", "SwarmState", "reset", "rollout", "spawn", "step"})


def __getattr__(name: str):
    if name in _WORLD:
        from hebbx.sim import world

        return getattr(world, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
