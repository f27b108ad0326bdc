"""The science layer's own pieces beside the simulator (hebbx.sim), the controllers
(hebbx.control) and MARL (hebbx.marl): the compile settings and numba helpers every kernel
uses (_jit, _fastmath, _simd), seeds (seeding), the paper's budget (budget), the table of
methods (methods), CMA-ES (cmaes), Baseline-A's switching rule (switching) and the one way
to write a file (atomic). Nothing here knows of specs, jobs or stores; everything above
builds on it.
"""
