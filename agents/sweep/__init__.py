"""Sweeps on Ray Tune: policies x env ids x disturbances x training seeds, locally or on a cluster.

``uwmanip sweep SPEC.yml [--address ADDR] [--out DIR] [--resume] [--max-concurrent K]``, or from Python::

    from agents.sweep import run_sweep
    result = run_sweep("sweeps/quick.yml")          # Ray starts in-process; results/sweeps/quick/

The spec (:mod:`agents.sweep.spec`), the trials (:mod:`agents.sweep.trial`), Ray Tune (:mod:`agents.sweep.runner`)
and the report (:mod:`agents.sweep.report`); docs/sweeps.md. Ray is imported only when a sweep runs.
"""

from agents.sweep.runner import SweepError, SweepResult, TrialOutcome, run_sweep
from agents.sweep.spec import SpecError, SweepSpec, TrialSpec, load_spec

__all__ = ["SpecError", "SweepError", "SweepResult", "SweepSpec", "TrialOutcome", "TrialSpec", "load_spec",
           "run_sweep"]
