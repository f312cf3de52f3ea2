"""``python -m reasoner_agent``: the same as ``oracle-grasp reasoner``."""

import sys

from reasoner_agent.cli import main

sys.exit(main())
