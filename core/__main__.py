"""``python -m lim.core``: the ``lim-core`` command, for a Python without its script on PATH."""

import sys

from lim.core.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
