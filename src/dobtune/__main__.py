import sys

from dobtune.cli import run

sys.exit(run())
