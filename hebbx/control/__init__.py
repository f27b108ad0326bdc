"""Controllers: bias-free tanh networks, ABCD plasticity, and the registry of kinds."""

from hebbx.control.network import batch_forward_update
from hebbx.control.registry import KINDS, Controller, make_controller

__all__ = ["KINDS", "Controller", "batch_forward_update", "make_controller"]
