"""``python -m asrn ...``: the same command line as ``asrn ...``."""

import sys

from asrn.cli import main

if __name__ == "__main__":
    sys.exit(main())
