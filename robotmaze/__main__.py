"""`python -m robotmaze` is the `robotmaze` command."""

import sys

from robotmaze.cli import main

sys.exit(main())
