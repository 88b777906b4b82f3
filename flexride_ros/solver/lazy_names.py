"""Package names resolved on first use (PEP 562), for packages whose ``__init__`` lists what
it offers without importing every module."""

from __future__ import annotations

import importlib
from typing import Any, Callable, Mapping


def lazy_names(
    package: str, namespace: dict, exports: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` (its ``__name__``; ``namespace``: its
    ``globals()``) that import ``exports[name]`` (a submodule) when ``name`` is first used and
    keep the value in ``namespace``."""

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{module}", package), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports))

    return __getattr__, __dir__
