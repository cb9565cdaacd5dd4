"""``python -m rlpilot`` = the ``rlpilot`` command."""

import sys

from rlpilot.cli import main

sys.exit(main())
