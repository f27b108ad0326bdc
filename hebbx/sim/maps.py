"""The light maps of the paper as closed-form formulas (values 0..255).

`light_at` is the one definition, compiled for the simulator's kernel; `light_grid` evaluates
it on a grid for plots. The authors' maps are MATLAB arrays (fudavd/EC_swarm,
`utils/Gradient Maps/*.mat`, 750 x 750 for 30 x 30 m); they carry no licence, so hebbx
implements formulas fitted to them. Arena side L, centre c = (cx, cy), p = (x, y):

- circular:        255 max(0, 1 - |p - c| / R), R = light_radius (15 m): `circle_30x30`,
                   exact. The moved light of the dynamic world is this map around the
                   switch centre with the switch radius (authors: `circle_corner_30x30`,
                   exactly (0, 0) and 30 m: 75 at the arena centre).
- linear:          255 (1 - x / L): `linear_30x30`, exact; brightest along x = 0.
- bimodal:         255 (g(p) - g(0, 0)) / (g(c1) - g(0, 0)), g(p) = exp(-|p - c1| / s) +
                   exp(-|p - c2| / s), peaks c1, c2 = (cx, cy -+ L/4), s = 7.52 m (for L = 30,
                   scaled with L): fitted to `bimodal_30x30`, RMS error 0.10 on 0..255.
- rosenbrock:      255 f(u, v) / f(-2, -1), u = -2 + 4x/L, v = -1 + 4y/L,
                   f = (1 - u)^2 + 100 (v - u^2)^2: maxima 2509 and 2501 at the corners
                   u = -+2, v = -1, a dark curved valley through the centre. A reconstruction
                   of `banana_30x30` ("a shallow centre with a local maximum and two distant
                   maxima"): the array itself could not be retrieved.
- bimodal_gauss:   hebbx's first reading (two Gaussians of 255, midpoint 150), an option.
- rosenbrock_log:  hebbx's first reading (255 (1 - log(1 + f) / log(1 + f_max)), a bright
                   banana valley), an option.
- raster:          an array from a file (hebbx.sim.raster), read as the authors' code reads
                   theirs (`raster_at`): row ceil(y s), column ceil(x s), s cells per metre.

Off the map (x or y outside [0, L]) the light is 0 (`offmap = "zero"`, the default); with
`offmap = "wrap"` it reads as the authors' code does: an index outside the array becomes
index 0, so the out-of-range coordinate is read as 0 (on the linear map: the brightest
column). A raster applies the same two modes to its indices: an index outside the array
reads light 0 ("zero") or index 0 ("wrap").
"""

from __future__ import annotations

import math

import numpy as np

from hebbx.core._jit import jit
from hebbx.sim.raster import lookup

CIRCULAR, LINEAR, BIMODAL, ROSENBROCK, BIMODAL_GAUSS, ROSENBROCK_LOG, RASTER = range(7)
MAP_CODES = {
    "circular": CIRCULAR,
    "linear": LINEAR,
    "bimodal": BIMODAL,
    "rosenbrock": ROSENBROCK,
    "bimodal_gauss": BIMODAL_GAUSS,
    "rosenbrock_log": ROSENBROCK_LOG,
    "raster": RASTER,
}
OFFMAP_CODES = {"zero": 0, "wrap": 1}

_BIMODAL_SCALE = 7.52 / 30.0  # decay length per metre of arena side (fitted at L = 30)
_BIMODAL_GAUSS_MID = 150.0
_ROSEN_FMAX = 9.0 + 100.0 * 25.0  # f(-2, -1) = 2509


@jit(inline="always")
def _bimodal_g(x, y, cx, cy, offset, s):
    d1 = math.sqrt((x - cx) ** 2 + (y - (cy - offset)) ** 2)
    d2 = math.sqrt((x - cx) ** 2 + (y - (cy + offset)) ** 2)
    return math.exp(-d1 / s) + math.exp(-d2 / s)


@jit(inline="always")
def _rosen(x, y, arena):
    u = -2.0 + 4.0 * x / arena
    v = -1.0 + 4.0 * y / arena
    return (1.0 - u) ** 2 + 100.0 * (v - u * u) ** 2


@jit(inline="always")
def raster_at(raster, scale, x, y, offmap):
    """The authors' reading of an array (EC_swarm `Sensors.grad_sensor`): row ceil(y s),
    column ceil(x s), s = cells per metre (their 750 / 30 m = 25), so column j holds
    x in ((j - 1) / s, j / s]; an index outside the array reads 0 ("zero") or index 0
    ("wrap"). Indices stay floats until checked: far off the map no integer overflows."""
    col = np.ceil(x * scale)
    row = np.ceil(y * scale)
    if not (0.0 <= col < raster.shape[1]):
        if offmap == 0:
            return 0.0
        col = 0.0
    if not (0.0 <= row < raster.shape[0]):
        if offmap == 0:
            return 0.0
        row = 0.0
    return raster[int(row), int(col)]


@jit(inline="always")
def light_at(
    kind: int,
    x: float,
    y: float,
    arena: float,
    cx: float,
    cy: float,
    radius: float,
    offmap: int,
    raster,
    scale: float,
):
    """Light at (x, y); `raster` and `scale` are a raster map's array and cells per metre
    (a formula map never reads them)."""
    if kind == RASTER:
        return raster_at(raster, scale, x, y, offmap)
    if x < 0.0 or x > arena:
        if offmap == 0:
            return 0.0
        x = 0.0
    if y < 0.0 or y > arena:
        if offmap == 0:
            return 0.0
        y = 0.0
    if kind == CIRCULAR:
        r = math.sqrt((x - cx) ** 2 + (y - cy) ** 2)
        return 255.0 * max(0.0, 1.0 - r / radius)
    if kind == LINEAR:
        return 255.0 * (1.0 - x / arena)
    if kind == BIMODAL:
        offset = arena / 4.0
        s = _BIMODAL_SCALE * arena
        g0 = _bimodal_g(0.0, 0.0, cx, cy, offset, s)
        peak = _bimodal_g(cx, cy - offset, cx, cy, offset, s)
        return 255.0 * (_bimodal_g(x, y, cx, cy, offset, s) - g0) / (peak - g0)
    if kind == ROSENBROCK:
        return 255.0 * _rosen(x, y, arena) / _ROSEN_FMAX
    if kind == BIMODAL_GAUSS:
        offset = arena / 4.0
        two_s2 = offset * offset / math.log(255.0 / _BIMODAL_GAUSS_MID)
        d1 = (x - cx) ** 2 + (y - (cy - offset)) ** 2
        d2 = (x - cx) ** 2 + (y - (cy + offset)) ** 2
        return 255.0 * math.exp(-min(d1, d2) / two_s2)
    # ROSENBROCK_LOG
    return 255.0 * (1.0 - math.log1p(_rosen(x, y, arena)) / math.log1p(_ROSEN_FMAX))


@jit()
def _light_many(kind, xs, ys, arena, cx, cy, radius, offmap, raster, scale, out):
    for k in range(xs.size):
        out[k] = light_at(kind, xs[k], ys[k], arena, cx, cy, radius, offmap, raster, scale)


def light(cfg, x, y, t_step: int = 0) -> np.ndarray:
    """Light at points (any broadcastable shapes) for a WorldConfig at control step `t_step`."""
    xs, ys = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    kind, cx, cy, radius = map_params(cfg, t_step)
    raster, scale = lookup(cfg)
    out = np.empty(xs.size)
    offmap = OFFMAP_CODES[cfg.offmap]
    _light_many(
        kind, xs.ravel(), ys.ravel(), cfg.arena_size, cx, cy, radius, offmap, raster, scale, out
    )
    return out.reshape(xs.shape)


def map_params(cfg, t_step: int) -> tuple[int, float, float, float]:
    """(map code, centre x, centre y, radius) in force at control step t_step."""
    if cfg.switch_step >= 0 and t_step >= cfg.switch_step:
        return (
            CIRCULAR,
            float(cfg.switch_centre[0]),
            float(cfg.switch_centre[1]),
            float(cfg.switch_radius),
        )
    cx, cy = cfg.centre
    return MAP_CODES[cfg.light_map], float(cx), float(cy), float(cfg.light_radius)


def light_grid(cfg, resolution: float = 0.1, t_step: int = 0):
    """(xs, ys, values[y, x]) over the arena, for figures. A raster is sampled at the centre
    of each of its cells (and of the cell before the first), one point per cell."""
    if map_params(cfg, t_step)[0] == RASTER:
        scale = lookup(cfg)[1]
        xs = (np.arange(math.ceil(cfg.arena_size * scale) + 1) - 0.5) / scale
        gx, gy = np.meshgrid(xs, xs)
        return xs, xs, light(cfg, gx, gy, t_step)
    xs = np.arange(0.0, cfg.arena_size + 1e-9, resolution)
    gx, gy = np.meshgrid(xs, xs)
    return xs, xs, light(cfg, gx, gy, t_step)
