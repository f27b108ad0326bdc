"""MARL tests run torch on one thread: fast on small nets, and bit-reproducible across processes."""

try:
    import torch
except ImportError:  # the marl extra is optional; the test modules skip themselves
    torch = None

if torch is not None:
    torch.set_num_threads(1)
