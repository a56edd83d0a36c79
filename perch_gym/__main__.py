"""``python -m perch_gym`` = the ``perch-gym`` command."""

import sys

from perch_gym.cli import main

sys.exit(main())
