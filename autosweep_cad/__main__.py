"""``python -m autosweep_cad`` is the ``autosweep`` command."""

import sys

from autosweep_cad.cli import main

if __name__ == "__main__":  # not when a worker process re-imports the main module
    sys.exit(main())
