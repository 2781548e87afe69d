"""Deprecated: the comparison moved to :mod:`uwmanip.compare` (above the controllers and the agents, where a
controller-only user looks for it). This alias goes in the release after 0.1."""

import warnings

from uwmanip.compare import *  # noqa: F401,F403
from uwmanip.compare import __all__  # noqa: F401

warnings.warn("agents.compare moved to uwmanip.compare; import it from there (this alias goes in the next "
              "release)", DeprecationWarning, stacklevel=2)
