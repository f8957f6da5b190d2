"""Run the command line as ``python -m agcctl.cli``."""

import sys

from agcctl.cli import main

sys.exit(main())
