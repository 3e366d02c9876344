"""`python -m softquad ...` is the `softquad` command (works without the console script on PATH)."""

import sys

from softquad.cli import main

sys.exit(main())
