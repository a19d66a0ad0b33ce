"""``python -m bayesupdate.cli``."""

import sys

from .app import main

sys.exit(main())
