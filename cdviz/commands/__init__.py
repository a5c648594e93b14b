"""The bigger ``cdviz`` subcommands, one module each; :mod:`cdviz.cli` registers them.

Each command module has ``add_parser(subparsers)`` and ``run(args) -> int``;
:mod:`cdviz.commands.console` holds what they share (exit codes, safe printing).
"""
