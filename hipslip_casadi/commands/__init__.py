"""Sub-commands of the ``hipslip`` CLI beyond ``solve`` and ``study``.

Each module here defines ``NAME`` (the sub-command), ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args)``; :mod:`hipslip_casadi.cli` finds
them automatically. ``run`` raises :class:`ParameterError` for invalid input
(exit 2) and :class:`GaitNotFoundError` when no verified result exists (exit 1),
and writes output files only through :mod:`hipslip_casadi.io`.
"""
