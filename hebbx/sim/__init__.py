"""The swarm world: light maps, kinematics, collisions, sensors (METHOD.md sections 1-2)."""

from hebbx.sim.config import ARENAS, WorldConfig, preset
from hebbx.sim.world import Recording, SwarmState, reset, rollout, spawn, step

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
