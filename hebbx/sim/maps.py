"""The light maps of the paper as closed-form formulas (values 0..255, 0 outside the arena).

`light_at` is the one definition, compiled for the simulator's kernel; `light_grid` evaluates
it on a grid for plots. Map formulas (arena side L, centre c = (cx, cy)):

- circular:   255 * max(0, 1 - r / R), r = |p - c|, R = light_radius (15 m).
- linear:     255 * (1 - x / L): brightest along x = 0.
- bimodal:    two Gaussian peaks of 255 at (cx, cy - L/4) and (cx, cy + L/4) (15, 7.5) and
              (15, 22.5); light = 255 * max(g1, g2), g = exp(-d^2 / (2 s^2)), with s chosen so
              that the midpoint (15, 15) reads 150: s^2 = (L/4)^2 / (2 ln(255/150)).
- rosenbrock: the arena mapped onto u in [-2, 2] (x), v in [-1, 3] (y) - the classic window -
              f = (1 - u)^2 + 100 (v - u^2)^2, light = 255 * (1 - log(1 + f) / log(1 + f_max)),
              f_max = f(-2, -1) = 2509: a bright curved valley (the 'banana') with its global
              maximum at u = v = 1 (22.5, 15), darker shoulders and corners. The authors' map
              file is not public; this is our written-down reading of "derived from the
              Rosenbrock function, rescaled to 0..255".
"""

from __future__ import annotations

import math

import numpy as np

from hebbx._jit import jit

CIRCULAR, LINEAR, BIMODAL, ROSENBROCK = 0, 1, 2, 3
MAP_CODES = {"circular": CIRCULAR, "linear": LINEAR, "bimodal": BIMODAL, "rosenbrock": ROSENBROCK}

_BIMODAL_MID_LEVEL = 150.0
_ROSEN_FMAX = 9.0 + 100.0 * 25.0


@jit(inline="always")
def light_at(kind: int, x: float, y: float, arena: float, cx: float, cy: float, radius: float):
    if x < 0.0 or y < 0.0 or x > arena or y > arena:
        return 0.0
    if kind == CIRCULAR:
        r = math.sqrt((x - cx) ** 2 + (y - cy) ** 2)
        return 255.0 * max(0.0, 1.0 - r / radius)
    if kind == LINEAR:
        return 255.0 * (1.0 - x / arena)
    if kind == BIMODAL:
        offset = arena / 4.0
        two_s2 = offset * offset / math.log(255.0 / _BIMODAL_MID_LEVEL)
        d1 = (x - cx) ** 2 + (y - (cy - offset)) ** 2
        d2 = (x - cx) ** 2 + (y - (cy + offset)) ** 2
        return 255.0 * math.exp(-min(d1, d2) / two_s2)
    # Rosenbrock
    u = -2.0 + 4.0 * x / arena
    v = -1.0 + 4.0 * y / arena
    f = (1.0 - u) ** 2 + 100.0 * (v - u * u) ** 2
    return 255.0 * (1.0 - math.log1p(f) / math.log1p(_ROSEN_FMAX))


@jit()
def _light_many(kind, xs, ys, arena, cx, cy, radius, out):
    for k in range(xs.size):
        out[k] = light_at(kind, xs[k], ys[k], arena, cx, cy, radius)


def light(cfg, x, y, t_step: int = 0) -> np.ndarray:
    """Light at points (any broadcastable shapes) for a WorldConfig at control step `t_step`."""
    xs, ys = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    kind, cx, cy = map_params(cfg, t_step)
    out = np.empty(xs.size)
    _light_many(kind, xs.ravel(), ys.ravel(), cfg.arena_size, cx, cy, cfg.light_radius, out)
    return out.reshape(xs.shape)


def map_params(cfg, t_step: int) -> tuple[int, float, float]:
    """(map code, centre x, centre y) in force at control step t_step (after a switch)."""
    if cfg.switch_step >= 0 and t_step >= cfg.switch_step:
        return CIRCULAR, float(cfg.switch_centre[0]), float(cfg.switch_centre[1])
    cx, cy = cfg.centre
    return MAP_CODES[cfg.light_map], float(cx), float(cy)


def light_grid(cfg, resolution: float = 0.1, t_step: int = 0):
    """(xs, ys, values[y, x]) over the arena, for figures."""
    xs = np.arange(0.0, cfg.arena_size + 1e-9, resolution)
    gx, gy = np.meshgrid(xs, xs)
    return xs, xs, light(cfg, gx, gy, t_step)
