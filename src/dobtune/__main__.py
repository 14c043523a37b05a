import sys

from dobtune.cli import main

sys.exit(main())
