"""CLI subcommands: one module per command, each with ``register(subparsers)``.

Modules named ``sim_<device>`` register under ``cellctl sim``; see :mod:`cellctl.cli`.
"""
