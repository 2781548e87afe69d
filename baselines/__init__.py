"""The controllers as policies: the paper's PID with gravity compensation, SMC and TSMC with the disturbance
observer, and the baselines RL is usually measured against, computed-torque control and nonlinear MPC on the
nominal model (each with an opt-in observer term). Each has SB3's ``predict`` and is built from an env's public
design data with ``from_env``. NMPC needs CasADi (the ``mpc`` extra), imported only when one is built."""

from baselines.controller import Controller, sig
from baselines.ctc import CTC, CTCDOB, CTCGains
from baselines.nmpc import NMPC, NMPCDOB, NMPCGains
from baselines.pid import PID, PIDGains
from baselines.smc import SMC, SMCGains
from baselines.tsmc_dob import TSMCDOB, DisturbanceObserver, TSMCDOBEq, TSMCDOBGains

__all__ = ["ALL_CONTROLLERS", "CONTROLLERS", "CTC", "CTCDOB", "MPC_CONTROLLERS", "NMPC", "NMPCDOB", "PID", "SMC",
           "TSMCDOB", "TSMCDOBEq", "CTCGains", "Controller", "DisturbanceObserver", "NMPCGains", "PIDGains",
           "SMCGains", "TSMCDOBGains", "sig"]

# The fast controllers (a step costs microseconds): the paper's three, TSMC+DOB with the standard equivalent
# term (not in the paper; opt-in in `uwmanip compare`), and computed-torque control with and without the observer.
CONTROLLERS: dict[str, type[Controller]] = {"PID": PID, "SMC": SMC, "TSMC+DOB": TSMCDOB, "TSMC+DOB+eq": TSMCDOBEq,
                                            "CTC": CTC, "CTC+DOB": CTCDOB}
# Nonlinear MPC solves an optimal control problem per step (milliseconds) and needs CasADi: opt-in.
MPC_CONTROLLERS: dict[str, type[Controller]] = {"NMPC": NMPC, "NMPC+DOB": NMPCDOB}
ALL_CONTROLLERS: dict[str, type[Controller]] = {**CONTROLLERS, **MPC_CONTROLLERS}
