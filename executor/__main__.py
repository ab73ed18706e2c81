"""``python -m executor``: see :mod:`executor.cli`.

Packages above the executor add subcommands through the ``executor.commands`` entry-point group
(``python -m executor run SCENARIO`` comes from ``scenarios``), so the executor never imports them.
"""

import sys
from importlib.metadata import entry_points

from executor.cli import main

sys.exit(main(extra_commands=[ep.load() for ep in entry_points(group="executor.commands")]))
