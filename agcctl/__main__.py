"""Run the command line as ``python -m agcctl``."""

import sys

from agcctl.cli import main

sys.exit(main())
