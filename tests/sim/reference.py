"""Plain per-robot Python statements of the simulator's rules, for the tests only.

Written from METHOD.md, independently of the kernel: atan2 bearings and explicit degree
intervals (the kernel uses rotated coordinates and comparisons), math.tanh, loops.
"""

from __future__ import annotations

import math


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def quadrant_of(bearing_deg: float) -> int:
    """front [-45, 45), left [45, 135), back [135, 180] U [-180, -135), right [-135, -45)."""
    if -45 <= bearing_deg < 45:
        return 0
    if 45 <= bearing_deg < 135:
        return 1
    if -135 <= bearing_deg < -45:
        return 3
    return 2


def sensors(pos, heading, light_values, sensor_range=2.0, empty=2.01):
    """Noise-free 9-input vectors, rescaled, for one world: list of lists."""
    n = len(pos)
    out = []
    for i in range(n):
        best = [None] * 4
        for j in range(n):
            if j == i:
                continue
            dx = pos[j][0] - pos[i][0]
            dy = pos[j][1] - pos[i][1]
            d = math.hypot(dx, dy)
            if d > sensor_range:
                continue
            bearing = math.degrees(wrap(math.atan2(dy, dx) - heading[i]))
            q = quadrant_of(bearing)
            if best[q] is None or d < best[q][0]:
                best[q] = (d, j)
        dist = [empty if b is None else b[0] for b in best]
        rel = [0.0 if b is None else wrap(heading[b[1]] - heading[i]) for b in best]
        vec = [d - 1.0 for d in dist] + [h / math.pi for h in rel]
        vec.append(light_values[i] / 127.5 - 1.0)
        out.append(vec)
    return out


def circular_light(x, y, arena=30.0, cx=15.0, cy=15.0, radius=15.0):
    if not (0 <= x <= arena and 0 <= y <= arena):
        return 0.0
    return 255.0 * max(0.0, 1.0 - math.hypot(x - cx, y - cy) / radius)


def hebbian_layer_update(w, pre, post, a, b, c, d, mu=0.1):
    """dW[i][j] = mu (A post_i pre_j + B pre_j + C post_i + D), elementwise loops."""
    return [
        [
            w[i][j]
            + mu * (a[i][j] * post[i] * pre[j] + b[i][j] * pre[j] + c[i][j] * post[i] + d[i][j])
            for j in range(len(pre))
        ]
        for i in range(len(post))
    ]


def forward(layers, x):
    """tanh MLP without biases: activations of every layer (input first)."""
    acts = [list(x)]
    for w in layers:
        prev = acts[-1]
        acts.append(
            [math.tanh(sum(w[i][j] * prev[j] for j in range(len(prev)))) for i in range(len(w))]
        )
    return acts
