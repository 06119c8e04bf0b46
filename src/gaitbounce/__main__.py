"""`python -m gaitbounce` runs the command line."""

import sys

from gaitbounce.cli import main

sys.exit(main())
