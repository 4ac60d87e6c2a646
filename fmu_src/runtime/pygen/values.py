"""The values of :mod:`fmu_src.runtime.pyfast`'s generator: :class:`S` (known at generation
time), :class:`D` (Python code of a value known at run time only), :class:`Tp` (a tuple of
known length), :class:`Lst` (a list built at generation time); what is known about them
(:func:`_static`, :func:`_truth`, :func:`_same_value`) and the exact source of a constant
(:func:`_literal`)."""

from __future__ import annotations

import math


class S:
    """A value known at generation time."""

    __slots__ = ("value",)

    def __init__(self, value):
        self.value = value


class D:
    """A value known at run time only: Python code of an expression. ``atomic``: a name
    or literal (cheap to repeat); ``raises``: evaluating it may raise; ``pure``: no side
    effect, so the same code on the same path is the same value; ``truth``: its truth
    value if known (``x and False``)."""

    __slots__ = ("code", "atomic", "raises", "pure", "truth")

    def __init__(self, code, atomic=False, raises=False, pure=True, truth=None):
        self.code, self.atomic, self.raises, self.pure, self.truth = (
            code, atomic, raises, pure, truth)


class Tp:
    """A tuple of known length whose elements are values."""

    __slots__ = ("elems",)

    def __init__(self, elems):
        self.elems = tuple(elems)


class Lst:
    """A list built at generation time (``out = []; out.append(v)``)."""

    __slots__ = ("elems",)

    def __init__(self, elems):
        self.elems = list(elems)



_NO_VALUE = object()


def _static(v):
    """The Python value of ``v`` if fully known, else ``_NO_VALUE``."""
    if isinstance(v, S):
        return v.value
    if isinstance(v, Tp):
        items = tuple(_static(e) for e in v.elems)
        return _NO_VALUE if any(i is _NO_VALUE for i in items) else items
    return _NO_VALUE


def _truth(v):
    """The truth value of ``v`` if known (True/False), else None."""
    if isinstance(v, S):
        try:
            return bool(v.value)
        except Exception:  # noqa: BLE001 - decided at run time then
            return None
    if isinstance(v, (Tp, Lst)):
        return len(v.elems) > 0
    if v.pure and not v.raises:
        return v.truth
    return None


def _same(a, b) -> bool:
    """Whether two known values are the same value (bits of floats included)."""
    if a is b:
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return repr(a) == repr(b)
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if a is None or isinstance(a, (int, str)):
        return a == b
    return False


def _same_value(a, b) -> bool:
    if isinstance(a, S) and isinstance(b, S):
        return _same(a.value, b.value)
    if isinstance(a, D) and isinstance(b, D):
        return a.atomic and a.code == b.code
    return a is b


def _literal(x):
    """Exact Python source of a constant, or None (then it is bound by name)."""
    t = type(x)
    if t is float:
        if not math.isfinite(x):
            return None
        r = repr(x)
        return f"({r})" if r.startswith("-") else r
    if t is int:
        return f"({x!r})" if x < 0 else repr(x)
    if t is bool or x is None or t is str:
        return repr(x)
    if t is tuple:
        parts = [_literal(i) for i in x]
        if any(p is None for p in parts):
            return None
        return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"
    return None

