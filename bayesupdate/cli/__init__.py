"""The ``bayesupdate`` command line: one module per subcommand (or pair of them).

:mod:`.app` holds the parser, ``modes``, ``export-case`` and ``update``;
:mod:`.montecarlo` ``simulate`` and ``montecarlo``; :mod:`.sample` ``sample``;
:mod:`.discover` ``discover``; :mod:`.demo` ``demo``.
"""

from .app import build_parser, main

__all__ = ["build_parser", "main"]
