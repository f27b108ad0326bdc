"""The paper's budget (METHOD section 4), stated once: the defaults of the swarm tasks'
configs, of CMA-ES, of `hebbx evolve` and of the Python API."""

SWARM_SIZE = 20  # robots per trial
REPEATS = 3  # trials per genome evaluation; its fitness is their median
POPULATION = 30  # CMA-ES offspring per generation (the MARL runs' too)
GENERATIONS = 100
REPETITIONS = 60  # trials per retest condition
