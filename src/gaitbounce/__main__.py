"""`python -m gaitbounce` runs the command line."""

import sys

from gaitbounce.cli import console

sys.exit(console())
