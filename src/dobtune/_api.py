"""The one ``__init__`` convention of dobtune's packages: a package's ``__init__`` is its public
API, a table {public name: module}, each name imported from its module on first use (PEP 562).
Importing a package then costs nothing, and no import order can cycle through an ``__init__``.
"""
from __future__ import annotations

import importlib


def lazy_api(namespace, api):
    """``(__getattr__, __dir__)`` for the package whose globals are ``namespace``: ``api`` maps
    each public name to the module (dotted, absolute) that defines it."""
    package = namespace["__name__"]

    def __getattr__(name):
        module = api.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def __dir__():
        return sorted(set(namespace) | set(api))

    return __getattr__, __dir__
