"""``python -m uwmanip``: the ``uwmanip`` command line (uwmanip/cli.py)."""

import sys

from uwmanip.cli import main

sys.exit(main())
