"""The command lines of :mod:`scenarios`; library code never lives here.

- :mod:`scenarios.cli.app`: ``python -m scenarios COMMAND``, one module per command beside it;
- :mod:`scenarios.cli.executor_run`: ``python -m executor run SCENARIO|DIR``, registered with the
  executor's command line through the ``executor.commands`` entry point;
- :mod:`scenarios.cli.contract`: the exit-status contract; :mod:`scenarios.cli.values`: option
  value types.
"""
