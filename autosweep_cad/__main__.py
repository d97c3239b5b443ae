"""``python -m autosweep_cad`` is the ``autosweep`` command."""

import sys

from .cli import main

sys.exit(main())
