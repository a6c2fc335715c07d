#!/usr/bin/env python
"""ArduPilot's own avoidance beside the project's shields on ArduCopter SITL (see ``--help``)."""

import sys

from safeteleop_gym.backends.ardupilot.baseline import main

if __name__ == "__main__":
    sys.exit(main())
