"""``python -m stlopt.tasks.stlpy [--check]``: (re)write or check the generated task files."""

import sys

from . import main

sys.exit(main())
