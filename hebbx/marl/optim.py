"""Adam over stacked parameters (hebbx.marl.stacked): torch's fused Adam, one kernel call
per step for all members, each member's slice stepped as its own tensor.

Adam is elementwise, but torch's fused CPU kernel rounds its vectorised body and its scalar
tail differently (measured: exp_avg_sq differs in the last bit). Stepped whole, a stack would
move some of a member's elements between the two; as views, every element falls where it did
in the member's own optimiser, so the numbers are those of ``torch.optim.Adam(fused=True)``
per agent (tests/marl/test_marl_stacked.py).

State dicts are ``torch.optim.Adam``'s, one per group of members (an agent's optimiser: its
actor, or its twin critics in order), so checkpoints keep the per-agent layout.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

BETAS, EPS = (0.9, 0.999), 1e-8  # torch.optim.Adam's defaults, as hebbx has always used them


def _group(lr: float, n_params: int) -> dict[str, Any]:
    """A param group as torch.optim.Adam(params, lr=lr, fused=True) writes it (torch 2.13)."""
    return {
        "lr": lr,
        "betas": BETAS,
        "eps": EPS,
        "weight_decay": 0,
        "amsgrad": False,
        "maximize": False,
        "foreach": None,
        "capturable": False,
        "differentiable": False,
        "fused": True,
        "decoupled_weight_decay": False,
        "params": list(range(n_params)),
    }


def member_views(tensors: Sequence[torch.Tensor]) -> list[torch.Tensor]:
    """Every member's slice of every stacked tensor, as its own (contiguous) view."""
    return [view for t in tensors for view in t.detach().unbind(0)]


class StackedAdam:
    """Adam (lr, torch's default betas and eps, no weight decay) over stacked parameters."""

    def __init__(self, params: Sequence[torch.Tensor], lr: float) -> None:
        self.params = list(params)
        self.lr = lr
        self.exp_avg = [torch.zeros_like(p) for p in self.params]
        self.exp_avg_sq = [torch.zeros_like(p) for p in self.params]
        # torch's fused Adam counts steps in a float32 tensor per parameter; all count alike
        self.step_count = torch.zeros((), dtype=torch.float32, device=self.params[0].device)

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self) -> None:
        grads = [p.grad for p in self.params]
        if any(g is None for g in grads):
            raise ValueError("StackedAdam: a parameter has no gradient")
        self.step_count += 1
        views = [member_views(ts) for ts in (self.params, grads, self.exp_avg, self.exp_avg_sq)]
        torch._fused_adam_(
            *views,
            [],
            [self.step_count] * len(views[0]),
            amsgrad=False,
            lr=self.lr,
            beta1=BETAS[0],
            beta2=BETAS[1],
            weight_decay=0.0,
            eps=EPS,
            maximize=False,
            grad_scale=None,
            found_inf=None,
        )

    # ----- persistence: torch.optim.Adam's state dicts, one per group of members ----------------
    def state_dicts(self, groups: Sequence[Sequence[int]]) -> list[dict[str, Any]]:
        """One Adam state dict per group; its parameters are each member's, member by member.
        Before the first step the state is empty, as torch's is."""
        out = []
        for members in groups:
            slots = [(m, k) for m in members for k in range(len(self.params))]
            state = {}
            if self.step_count.item() > 0:
                state = {
                    j: {
                        "step": self.step_count.clone(),
                        "exp_avg": self.exp_avg[k][m].clone(),
                        "exp_avg_sq": self.exp_avg_sq[k][m].clone(),
                    }
                    for j, (m, k) in enumerate(slots)
                }
            out.append({"state": state, "param_groups": [_group(self.lr, len(slots))]})
        return out

    @torch.no_grad()
    def load_state_dicts(self, state_dicts: Sequence[dict[str, Any]], groups) -> None:
        if len(state_dicts) != len(groups):
            raise ValueError(f"StackedAdam: {len(state_dicts)} state dicts for {len(groups)}")
        steps = set()
        for sd, members in zip(state_dicts, groups, strict=True):
            slots = [(m, k) for m in members for k in range(len(self.params))]
            (group,) = sd["param_groups"]
            want = _group(self.lr, len(slots))
            for key in ("lr", "betas", "eps", "weight_decay", "amsgrad", "maximize", "params"):
                if tuple(_listed(group[key])) != tuple(_listed(want[key])):
                    raise ValueError(f"StackedAdam: the state dict's {key} is {group[key]!r}")
            state = sd["state"]
            if not state:
                steps.add(0.0)
                continue
            if sorted(state) != list(range(len(slots))):
                raise ValueError("StackedAdam: a state dict without state for every parameter")
            for j, (m, k) in enumerate(slots):
                steps.add(float(state[j]["step"]))
                self.exp_avg[k][m].copy_(state[j]["exp_avg"])
                self.exp_avg_sq[k][m].copy_(state[j]["exp_avg_sq"])
        if len(steps) != 1:
            raise ValueError(f"StackedAdam: the members were stepped unequally often: {steps}")
        if steps == {0.0}:
            for t in (*self.exp_avg, *self.exp_avg_sq):
                t.zero_()
        self.step_count.fill_(steps.pop())


def _listed(value: Any) -> list:
    return list(value) if isinstance(value, list | tuple) else [value]


@torch.no_grad()
def soft_update(params: list[torch.Tensor], targets: list[torch.Tensor], tau: float) -> None:
    """Polyak averaging of each target tensor in place: theta' <- tau * theta + (1 - tau) *
    theta'. One multi-tensor call per operation instead of two per tensor: the same
    elementwise arithmetic, bit for bit."""
    if len(params) != len(targets):
        raise ValueError("soft_update: the networks differ in their parameters")
    torch._foreach_mul_(targets, 1.0 - tau)
    torch._foreach_add_(targets, params, alpha=tau)
