"""``python -m camera_agent``: the same as ``oracle-grasp camera``."""

import sys

from camera_agent.cli import main

sys.exit(main())
