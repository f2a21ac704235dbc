"""Public names of a package imported on first use (PEP 562), so that importing it stays cheap.

A package lists each public name with the module that defines it and takes its hooks from here:

    __all__, __getattr__, __dir__ = lazy_exports(__name__, {"HilLog": "cell.dry_run.log", ...})

The emulator processes, for example, import a few submodules of ``cell.dry_run`` without
loading h5py, MuJoCo or the planner, and ``import models.errors`` does not load trimesh.
"""

import importlib
import sys
from collections.abc import Callable, Mapping


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[list[str], Callable[[str], object], Callable[[], list[str]]]:
    """The ``__all__``, ``__getattr__`` and ``__dir__`` of a package whose names load on first use.

    Args:
        package: The package's ``__name__``.
        exports: Public name -> the module that defines it (``"HilLog": "cell.dry_run.log"``).

    Returns:
        ``(__all__, __getattr__, __dir__)``; a name once loaded is kept in the package.
    """
    names = sorted(exports)

    def __getattr__(name: str) -> object:
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(exports[name]), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return names

    return names, __getattr__, __dir__


__all__ = ["lazy_exports"]
