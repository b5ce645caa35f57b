"""Filter modules: one filter a module, each declaring itself with
:func:`gst_filters.registry.register_filter`.  Nothing here lists them: every
module of this package is imported once by :func:`load_all`.
"""

from __future__ import annotations

import importlib
import pkgutil

_loaded = False


def load_all() -> None:
    """Import every filter module of this package (once)."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}")
