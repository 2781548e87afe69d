"""Deprecated: the command line moved to :mod:`uwmanip.cli` (``uwmanip`` and ``python -m uwmanip`` run it).
This alias goes in the release after 0.1."""

import sys
import warnings

from uwmanip.cli import build_parser, main  # noqa: F401

warnings.warn("agents.cli moved to uwmanip.cli; run `uwmanip` or `python -m uwmanip` (this alias goes in the next "
              "release)", DeprecationWarning, stacklevel=2)

if __name__ == "__main__":
    sys.exit(main())
