"""Field validators for frozen config dataclasses: the one set every stage config uses.

Each checks one field of ``obj`` in ``__post_init__``, coerces it (``1`` -> ``1.0`` for a
real field, a numpy integer -> ``int``) with ``object.__setattr__``, and raises
``error`` (default :class:`~harness.core.errors.ConfigError`) with a message that starts
with the field name and says what is allowed, e.g.
``grip_force_n = -1.0 is out of range; allowed (0, 1000]``. The experiment loader turns
that field name into the TOML key path (``simulation.grip_force_n``).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Sequence
from numbers import Integral, Real

from harness.core.errors import ConfigError


def real(obj, name: str, lo: float = -math.inf, hi: float = math.inf, *,
         lo_open: bool = False, hi_open: bool = False, optional: bool = False,
         error: type[Exception] = ConfigError) -> None:
    """A finite real number in the interval (open or closed at each end), or None."""
    v = getattr(obj, name)
    if v is None and optional:
        return
    ok = isinstance(v, Real) and not isinstance(v, bool) and math.isfinite(float(v))
    if ok:
        f = float(v)
        ok = (f > lo if lo_open else f >= lo) and (f < hi if hi_open else f <= hi)
    if not ok:
        lb, rb = "(" if lo_open else "[", ")" if hi_open else "]"
        raise error(f"{name} = {v!r} is out of range; allowed a number in {lb}{lo:g}, "
                    f"{hi:g}{rb}" + (" or None" if optional else ""))
    object.__setattr__(obj, name, float(v))


def integer(obj, name: str, lo: int | None = None, hi: int | None = None, *,
            optional: bool = False, error: type[Exception] = ConfigError) -> None:
    """An integer in [lo, hi] (either bound may be None), or None when optional."""
    v = getattr(obj, name)
    if v is None and optional:
        return
    ok = isinstance(v, Integral) and not isinstance(v, bool) \
        and (lo is None or v >= lo) and (hi is None or v <= hi)
    if not ok:
        rng = (f">= {lo}" if hi is None else f"in [{lo}, {hi}]") if lo is not None else \
            (f"<= {hi}" if hi is not None else "")
        raise error(f"{name} = {v!r} is out of range; allowed an integer {rng}".rstrip()
                    + (" or None" if optional else ""))
    object.__setattr__(obj, name, int(v))


def boolean(obj, name: str, *, error: type[Exception] = ConfigError) -> None:
    v = getattr(obj, name)
    if not isinstance(v, bool):
        raise error(f"{name} = {v!r} must be true or false")


def suggest(value: object, valid: Sequence[str], cutoff: float = 0.6) -> str:
    """``"did you mean 'x'? "`` for the closest valid name, or "" when none is close.

    Case-insensitive: 'random4SP' was offered 'random' (difflib compares case-sensitively,
    and 'random' shares more characters) instead of 'random4sp'.
    """
    text = str(value)
    lower: dict[str, str] = {}
    for v in valid:
        lower.setdefault(str(v).lower(), str(v))
    if text.lower() in lower:
        return f"did you mean {lower[text.lower()]!r}? "
    close = difflib.get_close_matches(text.lower(), list(lower), n=1, cutoff=cutoff)
    return f"did you mean {lower[close[0]]!r}? " if close else ""


def choice(obj, name: str, allowed: Sequence[str], *,
           error: type[Exception] = ConfigError) -> None:
    """One of ``allowed`` (the message suggests the closest one)."""
    v = getattr(obj, name)
    if v not in allowed:
        hint = suggest(v, allowed)
        raise error(f"{name} = {v!r} is unknown; {hint}choose one of {', '.join(allowed)}")


def reals(obj, name: str, lo: float = -math.inf, hi: float = math.inf, *,
          length: int | None = None, min_length: int = 1,
          error: type[Exception] = ConfigError) -> None:
    """A tuple of finite reals in [lo, hi] (of ``length`` values, or at least min_length)."""
    v = getattr(obj, name)
    try:
        vals = tuple(float(x) for x in v)
        ok = all(math.isfinite(x) and lo <= x <= hi for x in vals) and \
            not any(isinstance(x, bool) for x in v)
    except (TypeError, ValueError):
        vals, ok = (), False
    n_ok = len(vals) == length if length is not None else len(vals) >= min_length
    if not (ok and n_ok):
        count = f"{length}" if length is not None else f"at least {min_length}"
        raise error(f"{name} = {v!r} is out of range; allowed {count} numbers in "
                    f"[{lo:g}, {hi:g}]")
    object.__setattr__(obj, name, vals)
