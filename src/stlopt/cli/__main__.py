"""``python -m stlopt.cli``: the ``stlopt`` command."""

import sys

from . import main

sys.exit(main())
