"""The paper's controllers as policies: PID with gravity compensation, SMC, and TSMC with the disturbance
observer. Each has SB3's ``predict`` and is built from an env's public design data with ``from_env``."""

from baselines.controller import Controller, sig
from baselines.pid import PID, PIDGains
from baselines.smc import SMC, SMCGains
from baselines.tsmc_dob import TSMCDOB, TSMCDOBEq, TSMCDOBGains

__all__ = ["CONTROLLERS", "PID", "SMC", "TSMCDOB", "TSMCDOBEq", "Controller", "PIDGains", "SMCGains", "TSMCDOBGains",
           "sig"]

# The paper's three controllers, plus TSMC+DOB with the standard equivalent term (not in the paper; opt-in).
CONTROLLERS: dict[str, type[Controller]] = {"PID": PID, "SMC": SMC, "TSMC+DOB": TSMCDOB, "TSMC+DOB+eq": TSMCDOBEq}
