"""Compile-time specialization: one Python source, several compiled functions (internal).

:func:`rebind` copies a function with some of its global names bound to other objects
and gives the copy its own name (hence its own Numba cache entry). The arm uses it to
build, from the single source of the cascade, laws whose model terms are the ``n = 1``
or ``n = 2`` closed forms, so no runtime branch on ``n`` remains in a kernel's loop.
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any

__all__ = ["rebind"]


def rebind(func: Callable[..., Any], name: str, **bindings: Any) -> Callable[..., Any]:
    """``func``'s code under the name ``name`` with the globals in ``bindings`` replaced."""
    glb = dict(func.__globals__)
    glb.update(bindings)
    code = func.__code__
    code = code.replace(co_name=name, co_qualname=name) if hasattr(code, "co_qualname") else code.replace(co_name=name)
    out = types.FunctionType(code, glb, name, func.__defaults__, func.__closure__)
    out.__qualname__ = name
    out.__module__ = func.__module__
    out.__doc__ = func.__doc__
    out.__annotations__ = dict(func.__annotations__)
    return out
