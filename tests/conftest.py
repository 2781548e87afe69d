"""Test-session set-up for pytest-xdist (``make test`` runs ``-n auto``): one worker per CPU, each
single-threaded, and the numba kernels compiled once before the workers start.

* The workers (and the processes the tests start) run torch, OpenMP and BLAS on one thread: with a worker per
  CPU, a second thread per worker only oversubscribes the CPUs, and OpenMP's waiting threads spin (a notebook
  that trains an agent took 109 s beside the other worker instead of 23 s alone). numba's own thread pool is
  left as it is (tests set its thread count).
* The controlling process compiles (or loads) every kernel first: otherwise on a fresh clone each worker would
  compile the same kernels at the same time (20-30 s of CPU each) and race to write numba's cache. The chain
  kernel's entry points (uwmanip_gym._chain, some 40 s) compile meanwhile in a second process.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

_ONE_THREAD = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def _warm_kernels() -> None:
    """Run every comparison policy for a step's worth of episodes, batched and single, on both tasks: this
    compiles (or loads) the env, vector-env, controller and actor kernels into numba's cache."""
    import uwmanip_gym
    from uwmanip.compare import comparison_policies
    from uwmanip_gym.evaluation import evaluate

    paper_ids = uwmanip_gym.registry.env_ids("paper-arm")      # the controllers run on the paper's arm
    for env_id, policies in comparison_policies(paper_ids).items():
        for batched in (None, False):            # dt 0.05: short episodes (the kernels are the same)
            evaluate(policies, env_id, [0], env_kwargs={"randomize": True, "dt": 0.05}, progress=False,
                     batched=batched)


def _start_chain_warmup() -> subprocess.Popen:
    """Compile the chain kernel's entry points (tests/arm_fixtures.py) in a process of its own, on the other CPU
    while this one compiles the env's (numba compiles one function at a time per process)."""
    code = "import arm_fixtures; arm_fixtures.warm_chain_kernels()"
    return subprocess.Popen([sys.executable, "-c", code], cwd=Path(__file__).parent)


def pytest_configure(config) -> None:
    controller = not hasattr(config, "workerinput")
    if controller and (getattr(config.option, "numprocesses", None) or 0) and not config.option.collectonly:
        for name in _ONE_THREAD:              # inherited by the workers, before they import torch or numpy
            os.environ.setdefault(name, "1")
        chain = _start_chain_warmup()
        _warm_kernels()
        if chain.wait() != 0:
            raise RuntimeError("compiling the chain kernel (tests/arm_fixtures.py warm_chain_kernels) failed")
