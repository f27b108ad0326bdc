"""Activation codes of a layer (they travel to the compiled kernels as an int array, one
per layer). Kept apart from hebbx.control.network so that checking a controller table
(registry) does not import numba."""

TANH, SOFTPLUS, SIGMOID, SIGMOID_SIGNED = 0, 1, 2, 3
ACTIVATIONS = {
    "tanh": TANH,
    "softplus": SOFTPLUS,
    "sigmoid": SIGMOID,
    "sigmoid_signed": SIGMOID_SIGNED,
}
