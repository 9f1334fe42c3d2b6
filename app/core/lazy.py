"""A package's public names resolved on first use (PEP 562), so that importing one light submodule
(``app.engine.frequencies``, ``app.analysis.constants``, ``app.scenario.catalog``) does not import
what the package's other names need (numba, SciPy, the pydantic models)."""

from __future__ import annotations

import sys
import types
from importlib import import_module


def export_lazily(package_name: str, sources: dict[str, tuple[str, ...]]) -> None:
    """Give the package ``package_name`` the public names ``sources`` lists (submodule -> names),
    each imported from its submodule when first asked for; ``__all__`` is those names."""
    package = sys.modules[package_name]
    lazy = {name: module for module, names in sources.items() for name in names}

    def __getattr__(name: str):
        if name not in lazy:
            raise AttributeError(f"module {package_name!r} has no attribute {name!r}")
        value = getattr(import_module(lazy[name]), name)
        setattr(package, name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(package)) | set(lazy))

    class LazyPackage(types.ModuleType):
        """Importing a submodule that shares a public name (``app.engine.simulate``) binds it as the
        package's attribute; the package's name stays the function, as it has always been."""

        def __setattr__(self, name: str, value) -> None:
            if isinstance(value, types.ModuleType) and lazy.get(name) == value.__name__:
                value = getattr(value, name)
            super().__setattr__(name, value)

    # A module's __getattr__ and __dir__ are its attributes (PEP 562), which mypy takes for methods.
    setattr(package, "__all__", sorted(lazy))
    setattr(package, "__getattr__", __getattr__)
    setattr(package, "__dir__", __dir__)
    package.__class__ = LazyPackage
