"""``python -m rlpilot`` = the ``rlpilot`` command."""

import sys

from rlpilot.cli import main

if __name__ == "__main__":  # not when a spawned worker imports the main module
    sys.exit(main())
