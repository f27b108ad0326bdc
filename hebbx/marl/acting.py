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

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

_SUPPORTED = (nn.Linear, nn.LayerNorm, nn.ReLU, nn.Tanh, nn.Identity)


def _relu(x: np.ndarray) -> None:
    np.maximum(x, 0.0, out=x)


def _tanh(x: np.ndarray) -> None:
    np.tanh(x, out=x)


class StackedActors:
    """``(n_agents, obs_dim) float32 -> (n_agents, act_dim) float32``, agent i through actor i.

    Supports the layers hebbx's actors are made of (Linear, LayerNorm, ReLU, Tanh, Identity);
    any other module raises ValueError at construction, so a new layer type cannot be
    silently skipped."""

    def __init__(self, actors: Sequence[nn.Module]) -> None:
        self._steps: list[tuple[str, tuple[np.ndarray, ...]]] = []
        self.refresh(actors)

    @staticmethod
    def _layers(actor: nn.Module) -> list[nn.Module]:
        layers = [m for m in actor.modules() if not list(m.children())]
        for m in layers:
            if not isinstance(m, _SUPPORTED):
                raise ValueError(f"StackedActors: no numpy form for layer {type(m).__name__}")
        return layers

    @torch.no_grad()
    def refresh(self, actors: Sequence[nn.Module]) -> None:
        """Copy the actors' current parameters (call after every update of the actors)."""
        per_agent = [self._layers(a) for a in actors]
        kinds = [[type(m) for m in layers] for layers in per_agent]
        if any(k != kinds[0] for k in kinds):
            raise ValueError("StackedActors: the agents' actors differ in their layers")
        steps = []
        for position, first in enumerate(per_agent[0]):
            same = [layers[position] for layers in per_agent]
            if isinstance(first, nn.Linear):
                weight = np.stack([m.weight.detach().cpu().numpy().T for m in same])
                bias = np.stack([_bias(m, m.out_features) for m in same])[:, None, :]
                steps.append(("linear", (np.ascontiguousarray(weight), bias)))
            elif isinstance(first, nn.LayerNorm):
                if len(first.normalized_shape) != 1:
                    raise ValueError("StackedActors: LayerNorm over more than the last axis")
                n = first.normalized_shape[0]
                gamma = np.stack([_affine(m.weight, n, 1.0) for m in same])[:, None, :]
                beta = np.stack([_affine(m.bias, n, 0.0) for m in same])[:, None, :]
                eps = np.float32(first.eps)
                steps.append(("layernorm", (gamma, beta, np.array(eps, np.float32))))
            elif isinstance(first, nn.ReLU):
                steps.append(("relu", ()))
            elif isinstance(first, nn.Tanh):
                steps.append(("tanh", ()))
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
                mean = x.mean(axis=-1, keepdims=True)
                centred = x - mean
                var = (centred * centred).mean(axis=-1, keepdims=True)
                x = centred / np.sqrt(var + eps) * gamma + beta
        return x[:, 0, :]


def _bias(linear: nn.Linear, n: int) -> np.ndarray:
    if linear.bias is None:
        return np.zeros(n, np.float32)
    return linear.bias.detach().cpu().numpy().astype(np.float32, copy=True)


def _affine(param: torch.Tensor | None, n: int, default: float) -> np.ndarray:
    if param is None:  # elementwise_affine = False
        return np.full(n, default, np.float32)
    return param.detach().cpu().numpy().astype(np.float32, copy=True)
