"""Controllers: bias-free tanh networks, ABCD plasticity, and the registry of kinds.

The compiled network (numba) is imported only when ``batch_forward_update`` is asked for,
so that checking a controller table does not import numba."""

from hebbx.control.registry import KINDS, Controller, make_controller

__all__ = ["KINDS", "Controller", "batch_forward_update", "make_controller"]


def __getattr__(name: str):
    if name == "batch_forward_update":
        from hebbx.control.network import batch_forward_update

        return batch_forward_update
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
