"""Robot-robot contact: overlapping discs pushed apart along the line of centres.

Gauss-Seidel sweeps (each overlapping pair is separated at once, later pairs see the moved
robots), at most `iterations` per step. A separated pair ends a hair more than min_d apart.
What a step guarantees (unless the sweeps run out: a pile denser than discs can pack keeps
its residual overlap into the next steps):
- all-pairs path (swarms up to grid_threshold): sweeps until one finds no overlapping pair,
  so no pair is closer than min_d beyond rounding (tests: d >= min_d (1 - 1e-9));
- cell-grid path (larger swarms): sweeps until one finds no overlap above SWEEP_TOLERANCE,
  so no pair overlaps by more than OVERLAP_BOUND = 1e-6 m (tests check it on a pressed pile);
  after PLAIN_SWEEPS sweeps the pushes are over-relaxed, so a pressed pile spreads in a few
  dozen sweeps rather than hundreds.

Small swarms sweep all pairs in index order. Large ones sweep over a cell grid, in cell order,
with cells of side 1.25 min_d: every robot sees only the few robots of its 3 x 3 cells. The
grid is rebuilt once a robot has moved more than min_d / 8 since the last build; until then
any pair closer than min_d was closer than 1.25 min_d at the build, so in neighbouring cells.
"""

from __future__ import annotations

import math

from hebbx.core._jit import jit
from hebbx.sim.neighbours import build_grid

# A robot may move SLACK min_d from where the grid saw it before the grid is rebuilt; cells of
# side (1 + 2 SLACK) min_d then still hold every overlapping pair in neighbouring cells. Small
# cells keep a pile's sweep at a few pair checks per robot, and a rebuild (O(n)) is cheap.
SLACK = 0.125
# The grid path stops once a sweep met no overlap above this (m). Its pushes were each at most
# this much, so after the step no pair overlaps by more than a few of them: the stated bound
# is OVERLAP_BOUND. A pressed pile converges linearly in its last micrometres; this spares it
# hundreds of sweeps that would move robots by less than a nanometre.
SWEEP_TOLERANCE = 1e-7
OVERLAP_BOUND = 1e-6
# A pile that the first PLAIN_SWEEPS grid sweeps leave overlapping gets over-relaxed pushes
# (OVER_RELAX times the overlap): plain Gauss-Seidel spreads a pressed pile by a fraction of
# the overlap per sweep and ran into the 1000-sweep cap (45 ms a step for 1000 robots in a
# 2 x 2 m box; 3 ms so). Contacts that resolve within PLAIN_SWEEPS (nearly every step of a
# swarm that is not pressed) are pushed exactly as before.
PLAIN_SWEEPS = 8
OVER_RELAX = 1.9


@jit(inline="always")
def _push_apart(pos, i, j, min_d, min_d2, over=1.0):
    """Separate i and j if they overlap (pushed `over` times as far as needed); returns the
    overlap (0.0: none)."""
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    d2 = dx * dx + dy * dy
    if d2 >= min_d2:
        return 0.0
    d = math.sqrt(d2)
    if d > 0.0:
        ux = dx / d
        uy = dy / d
    else:  # coincident: separate along x, deterministically
        ux = 1.0
        uy = 0.0
    # a hair more than the overlap, so rounding never leaves a residual overlap
    half = 0.5 * (min_d - d) * (1.0 + 1e-9) + 1e-12
    if over != 1.0:  # (a branch, not a product: over = 1 keeps the old bits)
        half *= over
    pos[i, 0] -= ux * half
    pos[i, 1] -= uy * half
    pos[j, 0] += ux * half
    pos[j, 1] += uy * half
    return min_d - d


@jit()
def collide_pairs(pos, n, min_d, iterations):
    """All pairs (i, j > i) in index order, per sweep."""
    min_d2 = min_d * min_d
    for _ in range(iterations):
        moved = False
        for i in range(n):
            for j in range(i + 1, n):
                if _push_apart(pos, i, j, min_d, min_d2) > 0.0:
                    moved = True
        if not moved:
            return


@jit()
def collide_grid(pos, n, min_d, iterations, cell_start, ids, xs, ys, cell_of, dims, anchor):
    """Pairs of neighbouring cells, robots in cell order; anchor (n, 2): positions at the
    last grid build."""
    min_d2 = min_d * min_d
    slack2 = (SLACK * min_d) ** 2
    stale = True
    for sweep in range(iterations):
        if not stale:
            for i in range(n):
                dx = pos[i, 0] - anchor[i, 0]
                dy = pos[i, 1] - anchor[i, 1]
                if dx * dx + dy * dy > slack2:
                    stale = True
                    break
        if stale:
            build_grid(pos, n, (1.0 + 2.0 * SLACK) * min_d, cell_start, ids, xs, ys, cell_of, dims)
            for i in range(n):
                anchor[i, 0] = pos[i, 0]
                anchor[i, 1] = pos[i, 1]
            stale = False
        nx = dims[0]
        ny = dims[1]
        worst = 0.0
        over = 1.0 if sweep < PLAIN_SWEEPS else OVER_RELAX
        for kk in range(n):
            # alternate directions: a push travels across a pile in one sweep either way
            k = kk if sweep % 2 == 0 else n - 1 - kk
            i = ids[k]
            c = cell_of[i]
            cx = c % nx
            cy = c // nx
            x0 = max(cx - 1, 0)
            x1 = min(cx + 1, nx - 1)
            for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
                for t in range(cell_start[gy * nx + x0], cell_start[gy * nx + x1 + 1]):
                    j = ids[t]
                    if j != i:  # each pair twice a sweep: the second sees the first push
                        worst = max(worst, _push_apart(pos, i, j, min_d, min_d2, over))
        if worst <= SWEEP_TOLERANCE:
            return
