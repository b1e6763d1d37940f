"""Small validation helpers shared by the parameter dataclasses (internal)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from .errors import ConfigError, FlexjointError, ParameterError


def as_real(name: str, value: Any) -> float:
    """Return ``value`` as a finite float or raise :class:`ParameterError`."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            import numpy as np

            if isinstance(value, np.generic) and np.issubdtype(type(value), np.number):
                value = float(value)
            else:
                raise TypeError
        except TypeError:
            raise ParameterError(
                f"{name} must be a number, got {type(value).__name__} {value!r}"
            ) from None
    try:
        out = float(value)
    except OverflowError:
        raise ParameterError(f"{name} must be finite, got an integer too large for a float") from None
    if not math.isfinite(out):
        raise ParameterError(f"{name} must be finite, got {out!r}")
    return out


def positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float that is > 0 (or >= 0 with ``allow_zero``)."""
    out = as_real(name, value)
    if out < 0 or (out == 0 and not allow_zero):
        need = "non-negative" if allow_zero else "positive"
        raise ParameterError(f"{name} must be {need}, got {out!r}")
    return out


def check_keys(where: str, data: Mapping[str, Any], allowed: Iterable[str]) -> None:
    """Raise :class:`ConfigError` naming any key of ``data`` not in ``allowed``."""
    allowed_set = set(allowed)
    unknown = sorted(set(data) - allowed_set)
    if unknown:
        raise ConfigError(
            f"unknown key(s) {', '.join(map(repr, unknown))} in {where}; "
            f"allowed: {', '.join(sorted(allowed_set))}"
        )


def check_count(
    name: str, value: Any, maximum: int, error: type[FlexjointError] = ParameterError
) -> int:
    """Return ``value`` as an int in ``[1, maximum]`` or raise ``error``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise error(f"{name} must be a positive integer, got {value!r}")
    if value > maximum:
        raise error(f"{name} must be at most {maximum}, got {value}")
    return int(value)


def path_arg(value: str) -> str:
    """Argparse ``type`` for path options: refuse an empty (or blank) path.

    An empty string would otherwise mean "the current directory" to :class:`pathlib.Path`
    and, for ``--output``, write results where the user did not ask for them.
    """
    if not value.strip():
        raise argparse.ArgumentTypeError("needs a non-empty path")
    return value


def read_toml_file(source: Any, what: str, hint: str = "give a .toml path") -> dict[str, Any]:
    """Parse a TOML file as data (``tomllib``: no code runs); errors name ``what`` and the file.

    Parameters
    ----------
    source : str or os.PathLike
        The file.
    what : str
        What the file holds, for messages (``"gains file"``, ``"plant file"``).
    hint : str
        The fix suggested when the file does not exist.

    Raises
    ------
    ConfigError
        If the path is invalid, a directory, missing, unreadable, not UTF-8 or not TOML.
    """
    from pathlib import Path

    import tomllib

    path = Path(source)
    try:
        is_dir = path.is_dir()
    except (OSError, ValueError) as exc:  # e.g. an embedded NUL byte
        raise ConfigError(f"invalid {what} path {str(path)!r}: {exc}") from None
    if is_dir:
        raise ConfigError(f"{what} {str(path)!r} is a directory; give a .toml file")
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{what} {str(path)!r} not found; {hint}") from None
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise ConfigError(f"cannot read {what} {str(path)!r}: {reason}") from None
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(f"{what} {str(path)!r} is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {str(path)!r} is not valid TOML: {exc}") from None
