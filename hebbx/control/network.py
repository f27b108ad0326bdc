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
from numba import njit


@njit(cache=True, inline="always")
def fast_tanh(v):
    """tanh via one exp: within 3e-16 of libm's tanh and about 3x faster; the hottest call
    of the simulator."""
    e = math.exp(-2.0 * abs(v))
    r = (1.0 - e) / (1.0 + e)
    return r if v >= 0.0 else -r


@njit(cache=True)
def forward_update(x, w, rules, sizes, plastic, mu, act_a, act_b, out):
    """Forward x (n_in, B) through weights w (P, B); then, if plastic, the ABCD update in place:
    dW[o, k] = mu * (A post_o pre_k + B pre_k + C post_o + D) with pre = the layer's input and
    post = its output. Each layer is updated right after its own forward, which equals
    updating after the whole pass since no layer's forward reads another's weights; the
    action therefore uses the weights from before the update. Writes outputs to out
    (n_out, B); act_a, act_b are scratch (max width, B)."""
    n_layers = sizes.size - 1
    n_params = w.shape[0]
    n_members = w.shape[1]
    for k in range(sizes[0]):
        for b in range(n_members):
            act_a[k, b] = x[k, b]
    off = 0
    src = act_a
    dst = act_b
    for layer in range(n_layers):
        n_in = sizes[layer]
        n_out = sizes[layer + 1]
        for o in range(n_out):
            for b in range(n_members):
                dst[o, b] = 0.0
            row = off + o * n_in
            for k in range(n_in):
                for b in range(n_members):
                    dst[o, b] += w[row + k, b] * src[k, b]
            for b in range(n_members):
                dst[o, b] = fast_tanh(dst[o, b])
        if plastic:
            for o in range(n_out):
                row = off + o * n_in
                for k in range(n_in):
                    p = row + k
                    ra = mu * rules[p]
                    rb = mu * rules[n_params + p]
                    rc = mu * rules[2 * n_params + p]
                    rd = mu * rules[3 * n_params + p]
                    for b in range(n_members):
                        post = dst[o, b]
                        pre = src[k, b]
                        w[p, b] += ra * post * pre + rb * pre + rc * post + rd
        off += n_out * n_in
        tmp = src
        src = dst
        dst = tmp
    for o in range(sizes[n_layers]):
        for b in range(n_members):
            out[o, b] = src[o, b]


def batch_forward_update(x, weights, rules, sizes, plastic: bool, mu: float = 0.1):
    """Outputs (B, n_out) for inputs x (B, n_in) and member weights (P, B), updated in place
    when plastic (rules: flat [A|B|C|D] shared by all members, or empty)."""
    sizes = np.asarray(sizes, dtype=np.int64)
    xt = np.ascontiguousarray(np.asarray(x, dtype=np.float64).T)
    width = int(sizes.max())
    n_members = xt.shape[1]
    act_a = np.empty((width, n_members))
    act_b = np.empty((width, n_members))
    out = np.empty((int(sizes[-1]), n_members))
    rules = np.ascontiguousarray(rules, dtype=np.float64)
    forward_update(xt, weights, rules, sizes, bool(plastic), float(mu), act_a, act_b, out)
    return out.T.copy()
