"""The bias-free tanh network with optional ABCD plasticity, compiled once and shared by the
swarm kernel (all robots of a world) and the MARL adapters (all agents of an env).

Layout: members (robots or agents) are the innermost axis - inputs x[k, b], weights w[p, b] -
so every loop over members is a contiguous SIMD loop. The flat weight index p runs over the
layers' matrices W[post, pre] row-major, input layer first; rules are [A | B | C | D] over the
same index.
"""

from __future__ import annotations

import math

import numpy as np

from hebbx.control.activations import SIGMOID, SIGMOID_SIGNED, SOFTPLUS, TANH
from hebbx.core._fastmath import fast_tanh
from hebbx.core._jit import jit
from hebbx.core._simd import LANES, vadd, vload, vmul, vsplat, vstore


@jit(inline="always")
def _sigmoid(v):
    return 1.0 / (1.0 + math.exp(-v))


@jit(inline="always")
def activate(code, row, v):
    """The authors' reservoir uses softplus hidden units and sigmoid outputs whose second
    output is stretched to (-1, 1) (2 s - 1): SIGMOID_SIGNED keeps row 0 in (0, 1)."""
    if code == SOFTPLUS:
        return max(v, 0.0) + math.log1p(math.exp(-abs(v)))  # log(1 + e^v), no overflow
    if code == SIGMOID:
        return _sigmoid(v)
    if code == SIGMOID_SIGNED:
        sv = _sigmoid(v)
        return sv if row == 0 else 2.0 * sv - 1.0
    return fast_tanh(v)


@jit()
def forward_range(x, w, rules, sizes, acts, plastic, mu, act, acc, out, lo, hi):
    """Forward x (n_in, B) through weights w (P, B); then, if plastic, the ABCD update in place:
    dW[o, k] = mu * (A post_o pre_k + B pre_k + C post_o + D) with pre = the layer's input and
    post = its output. acts holds each layer's activation code (TANH for every layer of the
    paper's networks). Each layer is updated right after its own forward, which equals
    updating after the whole pass since no layer's forward reads another's weights; the
    action therefore uses the weights from before the update. Writes outputs to out
    (n_out, B). Scratch: act (n_layers + 1, max width, B) keeps every layer's activations
    (one buffer per layer, indexed, never swapped or sliced: views cost reference counting
    in the innermost loops); acc (B,) is no longer used. Only members lo..hi are touched
    (each member's numbers are computed alike in any range), so disjoint ranges may run in
    parallel.

    Members go in blocks of LANES (hebbx.core._simd), the last few one at a time; both compute
    every member's sums in the same order with the same operations, so the blocks change no
    bit of the result."""
    n_layers = sizes.size - 1
    n_params = w.shape[0]
    nb = w.shape[1]
    width = act.shape[1]
    blocks_end = lo + (hi - lo) // LANES * LANES
    for k in range(sizes[0]):
        for b in range(lo, hi):
            act[0, k, b] = x[k, b]
    off = 0
    for layer in range(n_layers):
        n_in = sizes[layer]
        n_out = sizes[layer + 1]
        pre_at = layer * width * nb  # flat index of act[layer, 0, 0]
        post_at = pre_at + width * nb
        for o in range(n_out):
            row = off + o * n_in
            for b in range(lo, blocks_end, LANES):
                s = vsplat(0.0)
                for k in range(n_in):
                    s = vadd(s, vmul(vload(w, (row + k) * nb + b), vload(act, pre_at + k * nb + b)))
                vstore(act, post_at + o * nb + b, s)
        for o in range(n_out):
            row = off + o * n_in
            for b in range(blocks_end, hi):
                s1 = 0.0
                for k in range(n_in):
                    s1 += w[row + k, b] * act[layer, k, b]
                act[layer + 1, o, b] = s1
            code = acts[layer]
            if code == TANH:  # the hot path
                for b in range(lo, hi):
                    act[layer + 1, o, b] = fast_tanh(act[layer + 1, o, b])
            else:
                for b in range(lo, hi):
                    act[layer + 1, o, b] = activate(code, o, act[layer + 1, o, b])
        if plastic:
            for o in range(n_out):
                row = off + o * n_in
                for k in range(n_in):
                    p = row + k
                    ra = mu * rules[p]
                    rb = mu * rules[n_params + p]
                    rc = mu * rules[2 * n_params + p]
                    rd = mu * rules[3 * n_params + p]
                    va = vsplat(ra)
                    vb = vsplat(rb)
                    vc = vsplat(rc)
                    vd = vsplat(rd)
                    for b in range(lo, blocks_end, LANES):
                        post = vload(act, post_at + o * nb + b)
                        pre = vload(act, pre_at + k * nb + b)
                        # the scalar line's operations in its order (see below)
                        dw = vadd(
                            vadd(vadd(vmul(vmul(va, post), pre), vmul(vb, pre)), vmul(vc, post)), vd
                        )
                        vstore(w, p * nb + b, vadd(vload(w, p * nb + b), dw))
                    for b in range(blocks_end, hi):
                        post1 = act[layer + 1, o, b]
                        pre1 = act[layer, k, b]
                        w[p, b] += ra * post1 * pre1 + rb * pre1 + rc * post1 + rd
        off += n_out * n_in
    for o in range(sizes[n_layers]):
        for b in range(lo, hi):
            out[o, b] = act[n_layers, o, b]


@jit()
def forward_update(x, w, rules, sizes, acts, plastic, mu, act, acc, out):
    """forward_range over every member."""
    forward_range(x, w, rules, sizes, acts, plastic, mu, act, acc, out, 0, w.shape[1])


def scratch(sizes, n_members: int):
    """(act, acc) buffers for forward_update."""
    width = int(max(sizes))
    return np.zeros((len(sizes), width, n_members)), np.zeros(n_members)


def batch_forward_update(x, weights, rules, sizes, plastic: bool, mu: float = 0.1, acts=None):
    """Outputs (B, n_out) for inputs x (B, n_in) and member weights (P, B), updated in place
    when plastic (rules: flat [A|B|C|D] shared by all members, or empty). acts: one
    activation code per layer (default tanh everywhere)."""
    sizes = np.asarray(sizes, dtype=np.int64)
    if acts is None:
        acts = np.full(sizes.size - 1, TANH, dtype=np.int64)
    acts = np.asarray(acts, dtype=np.int64)
    xt = np.ascontiguousarray(np.asarray(x, dtype=np.float64).T)
    act, acc = scratch(sizes, xt.shape[1])
    out = np.empty((int(sizes[-1]), xt.shape[1]))
    rules = np.ascontiguousarray(rules, dtype=np.float64)
    forward_update(xt, weights, rules, sizes, acts, bool(plastic), float(mu), act, acc, out)
    return out.T.copy()
