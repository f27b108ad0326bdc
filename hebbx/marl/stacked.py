"""Networks of one architecture, one per agent, as one: parameters with a leading member axis.

MADDPG and MATD3 keep an actor and one or two critics per agent, nothing shared. A Python loop
over agents made every layer n small calls; here every hidden Linear of all members is one
``torch.baddbmm`` (a critic's first layer reads the joint observation, one input for all), and
an update has no loop over agents but the few below.

The arithmetic is the per-agent modules', bit for bit (tests/marl/test_marl_stacked.py; the
stored multiwalker jobs re-run identically, docs/marl.md "Speed"). Where one batched call
would round differently, the op stays per member:
- LayerNorm: the kernel applies its affine scale inside its own expression; normalising all
  members in one call and scaling after rounds otherwise, so each member's slice is normalised
  by its own call;
- the output Linear (width act_dim or 1): the batched GEMM sums the critic's one-column
  product in another order than the single one (measured), so its forward is one ``addmm``
  per member, F.linear's own call;
- weight gradients are computed as grad^T @ x, the orientation of ``addmm``'s backward;
  x^T @ grad, autograd's for ``bmm``, differs on thin layers (measured).
The batched and single GEMMs agree on the hidden layers of hebbx's networks (measured at the
multiwalker and waterworld sizes, batch 32); on tiny layers (8 x 8 -> 2 in a batch of 8) the
batched forward sums otherwise, so the bits are claimed for the networks tested only.

The member networks' parameters travel as the per-member modules' state dicts (the checkpoint
layout of the per-agent code, which loads unchanged).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import torch
from torch import nn
from torch.nn import functional as F

from hebbx.marl.networks import LatentActionCritic

# (kind, parameter names, LayerNorm eps); kinds: linear, output, layer_norm, relu, tanh
Step = tuple[str, tuple[str, ...], float]


class _Linear(torch.autograd.Function):
    """x_i @ W_i^T + b_i for every member i; x is (m, B, in), or (B, in) shared by all."""

    @staticmethod
    def forward(ctx, x, weight, bias, per_member: bool):  # type: ignore[override]
        xs = x if x.dim() == 3 else x.expand(weight.shape[0], *x.shape)
        ctx.save_for_backward(x, weight)
        if per_member:  # F.linear's own call, member by member
            return torch.stack(
                [torch.addmm(b, xi, w.t()) for xi, w, b in zip(xs, weight, bias, strict=True)]
            )
        return torch.baddbmm(bias.unsqueeze(1), xs, weight.transpose(1, 2))

    @staticmethod
    def backward(ctx, grad):  # type: ignore[override]
        x, weight = ctx.saved_tensors
        gx = gw = gb = None
        if ctx.needs_input_grad[0]:
            gx = torch.bmm(grad, weight)
            if x.dim() == 2:
                gx = gx.sum(0)
        if ctx.needs_input_grad[1]:
            xs = x if x.dim() == 3 else x.expand(weight.shape[0], *x.shape)
            gw = torch.bmm(grad.transpose(1, 2), xs)
        if ctx.needs_input_grad[2]:
            gb = grad.sum(1)
        return gx, gw, gb, None


def _sequential_steps(seq: nn.Sequential, prefix: str) -> list[Step]:
    steps: list[Step] = []
    for name, m in seq.named_children():
        full = f"{prefix}{name}"
        if isinstance(m, nn.Linear):
            if m.bias is None:
                raise ValueError("StackedNetworks: a Linear without bias")
            steps.append(("linear", (f"{full}.weight", f"{full}.bias"), 0.0))
        elif isinstance(m, nn.LayerNorm):
            if len(m.normalized_shape) != 1:
                raise ValueError("StackedNetworks: LayerNorm over more than the last axis")
            names = (f"{full}.weight", f"{full}.bias") if m.elementwise_affine else ()
            if m.elementwise_affine and m.bias is None:
                raise ValueError("StackedNetworks: a LayerNorm without bias")
            steps.append(("layer_norm", names, float(m.eps)))
        elif isinstance(m, nn.ReLU):
            steps.append(("relu", (), 0.0))
        elif isinstance(m, nn.Tanh):
            steps.append(("tanh", (), 0.0))
        else:
            raise ValueError(f"StackedNetworks: no stacked form for layer {type(m).__name__}")
    return steps


def _mark_output(steps: list[Step]) -> list[Step]:
    last = max(k for k, step in enumerate(steps) if step[0] == "linear")
    return [("output", *s[1:]) if k == last else s for k, s in enumerate(steps)]


class StackedNetworks:
    """``len(nets)`` networks of one architecture (an ``nn.Sequential`` of Linear, LayerNorm,
    ReLU, Tanh, or a ``LatentActionCritic``), computed together; member i is ``nets[i]``.

    Call with the network's input: ``(m, B, in)`` per member or ``(B, in)`` shared by all.
    A critic takes observations and actions (concatenated for a plain one); ``count`` uses
    the first members only; ``frozen`` computes no parameter gradients."""

    def __init__(self, nets: Sequence[nn.Module]) -> None:
        template = nets[0]
        self.latent = isinstance(template, LatentActionCritic)
        if self.latent:
            self.obs_in, self.act_in = template.obs_in, template.act_in
            self.action_norm = template.action_norm
            steps = _sequential_steps(template.encoder, "encoder.") + _sequential_steps(
                template.head, "head."
            )
            self.n_encoder = len(template.encoder)
        elif isinstance(template, nn.Sequential):
            steps = _sequential_steps(template, "")
        else:
            raise ValueError(f"StackedNetworks: no stacked form for {type(template).__name__}")
        self.steps = _mark_output(steps)
        self.names = [name for name, _ in template.named_parameters()]
        if any([n for n, _ in net.named_parameters()] != self.names for net in nets):
            raise ValueError("StackedNetworks: the networks differ in their parameters")
        with torch.no_grad():
            self.params = {
                name: torch.stack([net.get_parameter(name).detach() for net in nets])
                for name in self.names
            }
        self.n = len(nets)

    # ----- computing ------------------------------------------------------------------------
    def __call__(
        self, *inputs: torch.Tensor, count: int | None = None, frozen: bool = False
    ) -> torch.Tensor:
        m = self.n if count is None else count
        p = self.params
        if frozen or m != self.n:  # a full slice of a leaf would cost a gradient copy
            p = {k: (v.detach() if frozen else v)[:m] for k, v in p.items()}
        if not self.latent:
            x = (
                inputs[0]
                if len(inputs) == 1
                else torch.cat([_per_member(t, m) for t in inputs], -1)
            )
            return self._run(self.steps, p, x, m)
        obs, actions = inputs
        if self.action_norm:  # AgileRL normalises the joint action when its encoder does
            actions = F.layer_norm(actions, (self.act_in,))
        h = self._run(self.steps[: self.n_encoder], p, obs, m)
        z = torch.cat([h, _per_member(actions, m)], dim=-1)
        return self._run(self.steps[self.n_encoder :], p, z, m)

    @staticmethod
    def _run(steps: list[Step], p: dict[str, torch.Tensor], x: torch.Tensor, m: int):
        for kind, names, eps in steps:
            if kind in ("linear", "output"):
                x = _Linear.apply(x, p[names[0]], p[names[1]], kind == "output")
            elif kind == "layer_norm":
                shape = x.shape[-1:]
                if names:  # unbind, not indexing: its backward stacks, without zero fills
                    members = zip(x.unbind(0), *(p[k].unbind(0) for k in names), strict=True)
                    x = torch.stack([F.layer_norm(xi, shape, w, b, eps) for xi, w, b in members])
                else:
                    x = F.layer_norm(x, shape, eps=eps)
            elif kind == "relu":
                x = torch.relu(x)
            else:
                x = torch.tanh(x)
        return x

    # ----- parameters -----------------------------------------------------------------------
    def parameters(self) -> list[torch.Tensor]:
        return list(self.params.values())

    def requires_grad_(self, flag: bool = True) -> StackedNetworks:
        for p in self.params.values():
            p.requires_grad_(flag)
        return self

    def to(self, device: torch.device) -> StackedNetworks:
        with torch.no_grad():
            self.params = {
                k: v.to(device).requires_grad_(v.requires_grad) for k, v in self.params.items()
            }
        return self

    def clone(self) -> StackedNetworks:
        """An independent copy without gradients (a target network)."""
        twin = object.__new__(StackedNetworks)
        twin.__dict__.update(self.__dict__)
        twin.params = {k: v.detach().clone() for k, v in self.params.items()}
        return twin

    def layers(self) -> Iterator[tuple[str, tuple[torch.Tensor, ...], float]]:
        """Each step with its stacked parameters, in order (for acting without torch)."""
        for kind, names, eps in self.steps:
            yield kind, tuple(self.params[n].detach() for n in names), eps

    def state_dicts(self) -> list[dict[str, torch.Tensor]]:
        """Member i's parameters under its module's state-dict names (copies)."""
        return [{k: v[i].detach().clone() for k, v in self.params.items()} for i in range(self.n)]

    @torch.no_grad()
    def load_state_dicts(self, state_dicts: Sequence[dict[str, torch.Tensor]]) -> None:
        if len(state_dicts) != self.n:
            raise ValueError(f"StackedNetworks: {len(state_dicts)} state dicts for {self.n}")
        for i, sd in enumerate(state_dicts):
            if sorted(sd) != sorted(self.names):
                raise ValueError(f"StackedNetworks: member {i}'s state dict has other names")
            for name, value in sd.items():
                self.params[name][i].copy_(value)


def _per_member(x: torch.Tensor, m: int) -> torch.Tensor:
    return x if x.dim() == 3 else x.expand(m, *x.shape)
