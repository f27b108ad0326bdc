"""MARL substrate: PettingZoo adapters, MADDPG and MATD3 (torch), a resumable trainer.

Modules (import them directly; this package imports nothing heavy on its own):

- ``envs``: ``make_env``, ``env_metadata``, ``run_episode``, observation stacking and seeding.
- ``evolved``: Hebbian / Baseline controllers on these envs (``EvolvedPolicy``,
  ``play_episode``) and the parallel ``PopulationEvaluator`` for CMA-ES.
- ``config``: ``MARLConfig`` (AgileRL tutorial hyper-parameters; no torch needed).
- ``common``: networks, replay buffer, exploration noise (re-exports ``MARLConfig``).
- ``maddpg`` / ``matd3``: the two learners (Lowe et al. 2017; Ackermann et al. 2019).
- ``networks``: their actor and critic modules; ``stacked``: all agents' networks as one
  (a leading agent axis); ``optim``: Adam over those; ``acting``: the actors in numpy.
- ``train``: ``train(...)``, evaluation on the same metric as ``run_episode``, checkpoints.
"""
