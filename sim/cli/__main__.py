"""``python -m hshade.sim.cli``, as ``hshade``."""

import sys

from . import main

sys.exit(main())
