"""Writes two_lights.npy, the example arena of docs/raster-maps.md: a 30 x 30 m arena of
150 x 150 cells (0.2 m) with a bright light (255, fading to 0 over 10 m) at (8, 22) and a
dimmer, wider one (170, over 14 m) at (22, 8); where they overlap the brighter one counts.

    .venv/bin/python docs/examples/make_two_lights.py

Row i holds y in ((i - 1) 0.2, i 0.2] and column j holds x likewise (hebbx reads arrays as
the authors' code does), so the values are taken at the cells' centres."""

from pathlib import Path

import numpy as np

CELLS, SIDE = 150, 30.0
LIGHTS = ((8.0, 22.0, 255.0, 10.0), (22.0, 8.0, 170.0, 14.0))  # x, y, peak, reach (m)


def two_lights() -> np.ndarray:
    centres = (np.arange(CELLS) - 0.5) * SIDE / CELLS
    x, y = np.meshgrid(centres, centres)  # rows from y, columns from x
    cones = [
        peak * np.clip(1 - np.hypot(x - lx, y - ly) / reach, 0, 1) for lx, ly, peak, reach in LIGHTS
    ]
    return np.rint(np.maximum(*cones)).astype(np.uint8)


if __name__ == "__main__":
    np.save(Path(__file__).with_name("two_lights.npy"), two_lights())
