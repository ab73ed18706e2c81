"""``python -m scenarios COMMAND``: see :mod:`scenarios.cli.app`."""

import sys

from scenarios.cli.app import main

sys.exit(main())
