"""``python -m learner.cli ...`` is ``lgpc ...``."""

import sys

from learner.cli import main

sys.exit(main())
