"""Nearest neighbour per 90-degree quadrant, all-pairs or over a cell grid, vectorisable.

For robot i every candidate j gets, in one branch-free loop over contiguous coordinates, its
squared distance, its quadrant in i's frame and a key: the float bits of d2 (which order as
d2 does, d2 >= 0) or NONE when out of range or j == i. Four integer minima give each
quadrant's nearest distance exactly; a second loop takes the smallest j at that distance.
So the answer is the old scalar walk's (strict '<' in index order: ties go to the smallest
j), and LLVM vectorises both loops, where the branchy walk ran a pair at a time.

The grid sorts robots into square cells (counting sort) and keeps their coordinates in cell
order, so the cells of one grid row next to a robot are one contiguous run.
"""

from __future__ import annotations

import numpy as np

from hebbx.core._fastmath import bits_as_float, fast_sincos, float_bits
from hebbx.core._jit import jit
from hebbx.core._simd import (
    LANES,
    mand,
    mnot,
    mor,
    vadd,
    veq,
    vlane,
    vle,
    vload,
    vlt,
    vmake,
    vmul,
    vneg,
    vramp,
    vselect,
    vsplat,
    vsub,
)

NONE = np.iinfo(np.int64).max
# Cells are this much wider than asked: a pair exactly `cell_min` apart (2 m for the
# sensors) then never lands two cells apart through rounding of (x - xmin) / side.
_CELL_MARGIN = 1.0 + 1e-6


@jit()
def build_grid(pos, n, cell_min, cell_start, ids, xs, ys, cell_of, dims):
    """Cells of side >= cell_min over the robots' bounding box, at most 4 n of them (memory
    O(n) however far robots spread). Robot order within a cell is by index. Writes
    cell_start (ncell + 1 offsets), ids / xs / ys in cell order, cell_of, dims = (nx, ny)."""
    xmin = pos[0, 0]
    xmax = xmin
    ymin = pos[0, 1]
    ymax = ymin
    for i in range(1, n):
        xmin = min(xmin, pos[i, 0])
        xmax = max(xmax, pos[i, 0])
        ymin = min(ymin, pos[i, 1])
        ymax = max(ymax, pos[i, 1])
    side = cell_min * _CELL_MARGIN
    # sized in floats first: a tiny cell over a wide box must not overflow an int
    while ((xmax - xmin) / side + 1.0) * ((ymax - ymin) / side + 1.0) > 4.0 * n:
        side *= 2.0
    nx = int((xmax - xmin) / side) + 1
    ny = int((ymax - ymin) / side) + 1
    ncell = nx * ny
    for c in range(ncell + 1):
        cell_start[c] = 0
    for i in range(n):
        cx = min(int((pos[i, 0] - xmin) / side), nx - 1)
        cy = min(int((pos[i, 1] - ymin) / side), ny - 1)
        c = cy * nx + cx
        cell_of[i] = c
        cell_start[c + 1] += 1
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
    for i in range(n):  # cell_start[c] doubles as the fill pointer, then is shifted back
        c = cell_of[i]
        k = cell_start[c]
        ids[k] = i
        xs[k] = pos[i, 0]
        ys[k] = pos[i, 1]
        cell_start[c] = k + 1
    for c in range(ncell, 0, -1):
        cell_start[c] = cell_start[c - 1]
    cell_start[0] = 0
    dims[0] = nx
    dims[1] = ny


@jit(inline="always")
def _scan(i, xi, yi, c, s, xs, ys, ids, lo, hi, range2, key, quad, at, m0, m1, m2, m3):
    """Candidates lo..hi into key / quad from offset `at`; running quadrant minima."""
    for k in range(lo, hi):
        dx = xs[k] - xi
        dy = ys[k] - yi
        d2 = dx * dx + dy * dy
        fx = dx * c + dy * s
        fy = -dx * s + dy * c
        # bearing quadrants by comparisons, ties on the half-open intervals: front [-45, 45)
        # is -fx <= fy < fx, left [45, 135) fy >= fx and fy > -fx, right [-135, -45)
        # -fy > fx and fy <= fx (each implies the sign of fx or fy), back the rest
        front = (-fx <= fy) & (fy < fx)
        left = (fy >= fx) & (fy > -fx)
        right = (-fy > fx) & (fy <= fx)
        q = 0 if front else (1 if left else (3 if right else 2))
        b = float_bits(d2) if (d2 <= range2) & (ids[k] != i) else NONE
        t = at + k - lo
        key[t] = b
        quad[t] = q
        m0 = min(m0, b if q == 0 else NONE)
        m1 = min(m1, b if q == 1 else NONE)
        m2 = min(m2, b if q == 2 else NONE)
        m3 = min(m3, b if q == 3 else NONE)
    return m0, m1, m2, m3


@jit(inline="always")
def _smallest_j(ids, lo, hi, key, quad, at, m0, m1, m2, m3, j0, j1, j2, j3):
    """Smallest id among candidates lo..hi that sit at their quadrant's minimum."""
    for k in range(lo, hi):
        t = at + k - lo
        b = key[t]
        q = quad[t]
        j = ids[k]
        j0 = min(j0, j if (q == 0) & (b == m0) else NONE)
        j1 = min(j1, j if (q == 1) & (b == m1) else NONE)
        j2 = min(j2, j if (q == 2) & (b == m2) else NONE)
        j3 = min(j3, j if (q == 3) & (b == m3) else NONE)
    return j0, j1, j2, j3


@jit(inline="always")
def _store(i, m0, m1, m2, m3, j0, j1, j2, j3, best_d2, best_j):
    """inf / -1 where the quadrant is empty."""
    ms = (m0, m1, m2, m3)
    js = (j0, j1, j2, j3)
    for q in range(4):
        if ms[q] == NONE:
            best_d2[i, q] = np.inf
            best_j[i, q] = -1
        else:
            best_d2[i, q] = bits_as_float(ms[q])
            best_j[i, q] = js[q]


@jit(inline="always")
def _quadrant_masks(dx, dy, c, s):
    """_scan's bearing quadrants for 4 candidates at once: the same operations, as masks
    (front, left, back, right); exactly one holds."""
    fx = vadd(vmul(dx, c), vmul(dy, s))
    fy = vadd(vmul(vneg(dx), s), vmul(dy, c))
    nfx = vneg(fx)
    front = mand(vle(nfx, fy), vlt(fy, fx))
    left = mand(vle(fx, fy), vlt(nfx, fy))
    right = mand(vlt(fx, vneg(fy)), vle(fy, fx))
    back = mnot(mor(mor(front, left), right))
    return front, left, back, right


@jit(inline="always")
def _block_step(xj, yj, j, block, ties):
    """Candidate j (at xj, yj) against a block of 4 robots: block = (x, y, cos, sin, own
    ids, range^2, minima m0..m3, their j0..j3). A quadrant's nearest is replaced by a
    strictly nearer candidate or, when `ties` (candidates not in index order), by an equally
    near one of smaller index: either way the smallest j at the smallest d2."""
    xi, yi, c, s, me, r2, m0, m1, m2, m3, j0, j1, j2, j3 = block
    dx = vsub(vsplat(xj), xi)
    dy = vsub(vsplat(yj), yi)
    d2 = vadd(vmul(dx, dx), vmul(dy, dy))
    jv = vsplat(float(j))
    d2 = vselect(mand(vle(d2, r2), mnot(veq(jv, me))), d2, vsplat(np.inf))
    front, left, back, right = _quadrant_masks(dx, dy, c, s)
    u0 = mand(front, vlt(d2, m0))
    u1 = mand(left, vlt(d2, m1))
    u2 = mand(back, vlt(d2, m2))
    u3 = mand(right, vlt(d2, m3))
    if ties:
        u0 = mor(u0, mand(front, mand(veq(d2, m0), vlt(jv, j0))))
        u1 = mor(u1, mand(left, mand(veq(d2, m1), vlt(jv, j1))))
        u2 = mor(u2, mand(back, mand(veq(d2, m2), vlt(jv, j2))))
        u3 = mor(u3, mand(right, mand(veq(d2, m3), vlt(jv, j3))))
    return (
        xi,
        yi,
        c,
        s,
        me,
        r2,
        vselect(u0, d2, m0),
        vselect(u1, d2, m1),
        vselect(u2, d2, m2),
        vselect(u3, d2, m3),
        vselect(u0, jv, j0),
        vselect(u1, jv, j1),
        vselect(u2, jv, j2),
        vselect(u3, jv, j3),
    )


@jit(inline="always")
def _block_start(xi, yi, c, s, me, range2):
    inf = vsplat(np.inf)
    none = vsplat(-1.0)  # "no neighbour": below every index (the tie rule relies on it)
    return (xi, yi, c, s, me, vsplat(range2), inf, inf, inf, inf, none, none, none, none)


@jit(inline="always")
def _block_store(robots, block, best_d2, best_j):
    """Lane l's minima to robot robots[l] (inf / -1 where a quadrant is empty)."""
    for lane in range(LANES):
        i = robots[lane]
        for q in range(4):
            best_d2[i, q] = vlane(block[6 + q], lane)
            best_j[i, q] = int(vlane(block[10 + q], lane))


@jit()
def nearest_pairs(lo, hi, n, px, py, ids, cos_h, sin_h, range2, best_d2, best_j, key, quad):
    """Robots lo..hi against all n (px, py: coordinates, ids: 0..n-1).

    Four robots at a time (hebbx.core._simd) walk the candidates j in index order and keep, per
    quadrant, the nearest so far, replaced only by a strictly nearer one: the scalar walk's
    answer (ties to the smallest j), with each d2 and bearing computed by _scan's operations.
    A block keeps its 8 running minima in registers, where one robot at a time paid a loop
    setup and 4 reductions per robot. Robots past the last block take the _scan route."""
    blocks_end = lo + (hi - lo) // LANES * LANES
    for b in range(lo, blocks_end, LANES):
        block = _block_start(
            vload(px, b), vload(py, b), vload(cos_h, b), vload(sin_h, b), vramp(float(b)), range2
        )
        for j in range(n):
            block = _block_step(px[j], py[j], j, block, False)
        _block_store((b, b + 1, b + 2, b + 3), block, best_d2, best_j)
    for i in range(blocks_end, hi):
        m0, m1, m2, m3 = _scan(
            i,
            px[i],
            py[i],
            cos_h[i],
            sin_h[i],
            px,
            py,
            ids,
            0,
            n,
            range2,
            key,
            quad,
            0,
            NONE,
            NONE,
            NONE,
            NONE,
        )
        j0, j1, j2, j3 = _smallest_j(
            ids, 0, n, key, quad, 0, m0, m1, m2, m3, NONE, NONE, NONE, NONE
        )
        _store(i, m0, m1, m2, m3, j0, j1, j2, j3, best_d2, best_j)


# The sensing grid's cells are half the range wide and a robot scans the 5 x 5 block around
# its cell (25 cells of (r/2)^2 = 6.25 r^2 of area, against 9 r^2 for 3 x 3 cells of side r).
SENSE_REACH = 2


@jit(inline="always")
def _window(c, nx, ny):
    """Cell columns x0..x1 (inclusive) and rows y0..y1 (exclusive) within SENSE_REACH of
    cell c."""
    cx = c % nx
    cy = c // nx
    return (
        max(cx - SENSE_REACH, 0),
        min(cx + SENSE_REACH, nx - 1),
        max(cy - SENSE_REACH, 0),
        min(cy + SENSE_REACH + 1, ny),
    )


@jit(inline="always")
def _nearest_one(
    i, c, s, nx, ny, pos, range2, best_d2, best_j, cell_start, ids, xs, ys, cell_of, key, quad
):
    """One robot against its window's candidates (heading's cos c, sin s)."""
    x0, x1, y0, y1 = _window(cell_of[i], nx, ny)
    m0 = NONE
    m1 = NONE
    m2 = NONE
    m3 = NONE
    at = 0
    for gy in range(y0, y1):  # each grid row's run of cells is contiguous
        a = cell_start[gy * nx + x0]
        b = cell_start[gy * nx + x1 + 1]
        m0, m1, m2, m3 = _scan(
            i, pos[i, 0], pos[i, 1], c, s, xs, ys, ids, a, b, range2, key, quad, at, m0, m1, m2, m3
        )  # fmt: skip
        at += b - a
    j0 = NONE
    j1 = NONE
    j2 = NONE
    j3 = NONE
    at = 0
    for gy in range(y0, y1):
        a = cell_start[gy * nx + x0]
        b = cell_start[gy * nx + x1 + 1]
        j0, j1, j2, j3 = _smallest_j(ids, a, b, key, quad, at, m0, m1, m2, m3, j0, j1, j2, j3)
        at += b - a
    _store(i, m0, m1, m2, m3, j0, j1, j2, j3, best_d2, best_j)


@jit()
def nearest_grid(
    lo,
    hi,
    pos,
    heading,
    range2,
    best_d2,
    best_j,
    cell_start,
    ids,
    xs,
    ys,
    cell_of,
    dims,
    key,
    quad,
):
    """The robots at places lo..hi of the cell order (ids[lo:hi]) against the robots of the
    cells within SENSE_REACH of their own (cells of side >= range / SENSE_REACH).

    Four consecutive robots of one cell share a window and go as a block (hebbx.core._simd);
    candidates come in cell order, so a block takes ties by index explicitly. The others go
    one at a time. The answer is the exact (d2, j) minimum either way, so it does not depend
    on which robots form blocks. Headings' sin and cos are computed here (fast_sincos, as
    the kernel does): a place range holds robots of any index."""
    nx = dims[0]
    ny = dims[1]
    k = lo
    while k < hi:
        i0 = ids[k]
        if k + LANES <= hi and cell_of[ids[k + LANES - 1]] == cell_of[i0]:
            i1 = ids[k + 1]
            i2 = ids[k + 2]
            i3 = ids[k + 3]
            s0, c0 = fast_sincos(heading[i0])
            s1, c1 = fast_sincos(heading[i1])
            s2, c2 = fast_sincos(heading[i2])
            s3, c3 = fast_sincos(heading[i3])
            block = _block_start(
                vload(xs, k),
                vload(ys, k),
                vmake(c0, c1, c2, c3),
                vmake(s0, s1, s2, s3),
                vmake(float(i0), float(i1), float(i2), float(i3)),
                range2,
            )
            x0, x1, y0, y1 = _window(cell_of[i0], nx, ny)
            for gy in range(y0, y1):
                for t in range(cell_start[gy * nx + x0], cell_start[gy * nx + x1 + 1]):
                    block = _block_step(xs[t], ys[t], ids[t], block, True)
            _block_store((i0, i1, i2, i3), block, best_d2, best_j)
            k += LANES
        else:
            s0, c0 = fast_sincos(heading[i0])
            _nearest_one(
                i0, c0, s0, nx, ny, pos, range2, best_d2, best_j, cell_start, ids, xs, ys,
                cell_of, key, quad,
            )  # fmt: skip
            k += 1
