"""hebbx: reproduce and extend "Emergent Heterogeneous Swarm Control Through Hebbian Learning"."""

__version__ = "0.1.0"
