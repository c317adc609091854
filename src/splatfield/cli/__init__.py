"""The `splatfield` command line: a thin layer over the library.

Every command maps to a library call (``sf.load``, ``sf.save``, ``splatfield.views.render_views``,
``splatfield.compare.compare_scenes`` ...); the error rule is in :mod:`splatfield.cli._run`.
"""

from ._app import app
from ._main import main

__all__ = ["app", "main"]
