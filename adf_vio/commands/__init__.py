"""One module per ``adf-vio`` subcommand.

Each module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
Modules import only the standard library at top level; heavy imports happen inside ``run``
so that ``adf-vio --help`` stays fast.
"""
