"""``python -m arm_agent``: the same as ``oracle-grasp arm``."""

import sys

from arm_agent.cli import main

sys.exit(main())
