"""uwmanip: the benchmark's comparison and command line, above the env (``uwmanip_gym``), the controllers
(``baselines``) and the RL agents (``agents``).

* :mod:`uwmanip.compare`: the paper's comparison as functions (``run_comparison``, ``write_comparison``), what
  ``uwmanip compare`` runs; it needs no RL code unless shipped agents take part.
* :mod:`uwmanip.claims`: the claims of the registry's tasks (``uwmanip_gym.registry``) checked on an evaluation.
* :mod:`uwmanip.figures`: compare's figures, drawn by worker processes.
* :mod:`uwmanip.cli`: ``uwmanip compare | train | sweep``.

Importing this package imports nothing else; each module imports what it needs.
"""
