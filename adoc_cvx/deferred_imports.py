"""Third-party submodules the package never uses, executed only when something uses them.

Two libraries the package depends on import, as a side effect, a submodule it never calls,
and these submodules set the start-up time of every command that solves a transport:

* POT's ``ot/__init__.py`` imports ``ot.datasets`` (toy data generators), which imports
  ``scipy.stats`` (0.37 s of POT's 0.41 s import in an ``adoc-cvx run``);
* SciPy's vendored ``array_api_compat.numpy`` clones numpy's namespace, which touches
  ``numpy.f2py`` (the Fortran wrapper generator, 0.05 s with the ``charset_normalizer`` it
  imports), on the first import of ``scipy.ndimage`` or ``scipy.spatial``.

``numpy.f2py`` is deferred when this module is imported, which ``adoc_cvx/__init__.py`` does
first, before anything imports scipy; ``ot.datasets`` just before the package imports POT
(:func:`adoc_cvx.ot.wg_metric._pot`), so that ``ot`` is imported right after.

:func:`defer_import` puts such a submodule in :data:`sys.modules` as a module whose code has
not run yet; the first access to an attribute it does not have runs the code in place (the
same object, so every reference sees the loaded module), as
:class:`importlib.util.LazyLoader` does. The standard LazyLoader cannot be used here: the
import system reads ``__spec__`` of a module it finds in :data:`sys.modules`, and Python 3.11's
LazyLoader loads the module on that read. Nothing changes for code that does use the
submodules, beyond when their code runs.

Decisions (docs/decisions.md, "io, api and CLI"):

* third-party submodules the run never uses are executed on first use
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
import types
import weakref
from typing import Any

import numpy  # noqa: F401 - the parent of numpy.f2py, which defer_import binds

__all__ = ["defer_import"]

_LOADERS: weakref.WeakKeyDictionary[types.ModuleType, Any] = weakref.WeakKeyDictionary()


class _DeferredModule(types.ModuleType):
    """A module whose code runs at the first access to an attribute it does not have."""

    def __getattr__(self, name: str) -> Any:
        loader = _LOADERS.pop(self, None)
        if loader is None:
            raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")
        self.__class__ = types.ModuleType
        try:
            loader.exec_module(self)
        except BaseException:
            if sys.modules.get(self.__name__) is self:
                del sys.modules[self.__name__]
            raise
        return getattr(self, name)


def defer_import(name: str) -> bool:
    """Register the submodule ``name`` (``"package.module"``) to run on first use.

    Parameters
    ----------
    name : str
        A submodule of a top-level package, e.g. ``"ot.datasets"``. Its package may or may
        not be imported yet; the package itself is not imported by this call.

    Returns
    -------
    bool
        True when the submodule is now deferred; False when it was already imported, or it
        (or its package) is not installed, in which case nothing changed.
    """
    parent_name, _, child = name.rpartition(".")
    if not parent_name or "." in parent_name:
        raise ValueError(f"defer_import takes 'package.module', got {name!r}")
    if name in sys.modules:
        return False
    parent = sys.modules.get(parent_name)
    if parent is not None:
        search = getattr(parent, "__path__", None)
    else:
        parent_spec = importlib.util.find_spec(parent_name)
        search = None if parent_spec is None else parent_spec.submodule_search_locations
    if search is None:
        return False
    spec = importlib.machinery.PathFinder.find_spec(name, list(search))
    if spec is None or spec.loader is None:
        return False
    module = importlib.util.module_from_spec(spec)
    module.__class__ = _DeferredModule
    _LOADERS[module] = spec.loader
    sys.modules[name] = module
    if parent is not None:
        # the parent's own lazy ``__getattr__`` (numpy's, for f2py) would import the name
        # again; bind it as the import system binds a loaded submodule. A package imported
        # later binds it with its own ``from . import child``.
        setattr(parent, child, module)
    return True


defer_import("numpy.f2py")
