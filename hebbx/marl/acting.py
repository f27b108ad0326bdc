"""Acting without torch: every agent's actor as stacked float32 numpy arrays.

A training step asks the actors for one action per agent. Through torch that is a module
call per layer and agent (9 for three agents with two hidden layers), each costing more in
call overhead than the arithmetic; on multiwalker it was about half of a training step's
time beside the env. ``StackedActors`` copies the actors' parameters into arrays of shape
(n_agents, in, out) once, after every update that changes them, and then computes all agents
in one batched matmul per layer.

The arithmetic is the actors' own (float32 throughout, the same layers in the same order),
but numpy's BLAS sums in another order than torch's, so actions can differ from a torch
forward in the last bits of float32: a run acting this way is a different run from one
acting through torch, and MARLConfig's job identity says which (``hebbx.marl.config``).
"""

from __future__ import annotations

import numpy as np
import torch

from hebbx.marl.stacked import StackedNetworks


def _relu(x: np.ndarray) -> None:
    np.maximum(x, 0.0, out=x)


def _tanh(x: np.ndarray) -> None:
    np.tanh(x, out=x)


def _mean_last(x: np.ndarray) -> np.ndarray:
    """``x.mean(axis=-1, keepdims=True)`` without its Python layers, to the bit: the same
    float32 sum, divided by the count in float32 where ``mean`` divides in float64 and rounds
    to float32 (both the correctly rounded quotient: float64 carries more than twice float32's
    precision)."""
    return np.add.reduce(x, axis=-1, keepdims=True) / x.shape[-1]


class StackedActors:
    """``(n_agents, obs_dim) float32 -> (n_agents, act_dim) float32``, agent i through actor i,
    from the actors' stacked parameters (``hebbx.marl.stacked.StackedNetworks``, which accepts
    only the layers computed here: Linear, LayerNorm, ReLU, Tanh)."""

    def __init__(self, actors: StackedNetworks) -> None:
        self._steps: list[tuple[str, tuple[np.ndarray, ...]]] = []
        self.refresh(actors)

    @torch.no_grad()
    def refresh(self, actors: StackedNetworks) -> None:
        """Copy the actors' current parameters (call after every update of the actors)."""
        steps = []
        for kind, params, eps in actors.layers():
            arrays = [p.cpu().numpy() for p in params]  # copied below: no alias of the live tensors
            if kind in ("linear", "output"):
                weight, bias = arrays
                weight = np.array(weight.transpose(0, 2, 1), np.float32, order="C")
                steps.append(("linear", (weight, np.array(bias[:, None, :], np.float32))))
            elif kind == "layer_norm":
                affine = tuple(np.array(a[:, None, :], np.float32) for a in arrays) or (1.0, 0.0)
                steps.append(("layernorm", (*affine, np.array(eps, np.float32))))
            else:
                steps.append((kind, ()))
        self._steps = steps

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)[:, None, :]
        for kind, params in self._steps:
            if kind == "linear":
                weight, bias = params
                x = np.matmul(x, weight)
                x += bias
            elif kind == "relu":
                _relu(x)
            elif kind == "tanh":
                _tanh(x)
            else:  # layernorm: biased variance over the last axis, as torch computes it
                gamma, beta, eps = params
                mean = _mean_last(x)
                centred = x - mean
                var = _mean_last(centred * centred)
                x = centred / np.sqrt(var + eps) * gamma + beta
        return x[:, 0, :]
