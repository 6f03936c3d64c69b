"""Strict number tokens for the text readers.

Python's ``float()`` and ``int()`` accept far more than any exchange format writes: ``1_000``,
Arabic-Indic or full-width digits, ``nan``, ``inf``, ``infinity``. A file holding any of these was
not written by a photogrammetry tool, so the readers accept ASCII decimal and exponent forms only
and refuse values that overflow to infinity, naming ``file:line``.
"""

from __future__ import annotations

import math
import re

from . import ParseError

__all__ = ["FLOAT_TOKEN", "INT_TOKEN", "float_problem", "parse_float", "parse_int"]

#: ``[+-]digits[.digits][e[+-]digits]`` or ``[+-].digits[...]``, ASCII digits only
FLOAT_TOKEN = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
INT_TOKEN = re.compile(r"[+-]?[0-9]+", re.ASCII)
#: longer integer tokens are refused before ``int()`` (no count in any of the formats needs more)
_MAX_INT_DIGITS = 20


def float_problem(token: str) -> str | None:
    """Why ``token`` is not a finite number in a file (``None`` when it is one)."""
    if FLOAT_TOKEN.fullmatch(token) is None:
        if token.lower().lstrip("+-") in ("nan", "inf", "infinity"):
            return f"not finite: {token!r}"
        return f"not a number: {token[:40]!r} (ASCII decimal or exponent form expected)"
    if not math.isfinite(float(token)):
        return f"not finite: {token[:40]!r} overflows float64"
    return None


def parse_float(token: str, path, line: int | None, what: str) -> float:
    """``token`` as a finite float, or :class:`ParseError` at ``path:line`` naming ``what``."""
    problem = float_problem(token)
    if problem is not None:
        raise ParseError(path, line, f"{what}: {problem}")
    return float(token)


def parse_int(token: str, path, line: int | None, what: str, *, low: int | None = None, high: int | None = None) -> int:
    """``token`` as an integer in ``[low, high]`` (either bound optional), or :class:`ParseError`."""
    if INT_TOKEN.fullmatch(token) is None or len(token) > _MAX_INT_DIGITS:
        raise ParseError(path, line, f"{what}: not an integer: {token[:40]!r}")
    value = int(token)
    if (low is not None and value < low) or (high is not None and value > high):
        bounds = f"[{'' if low is None else low}, {'' if high is None else high}]"
        raise ParseError(path, line, f"{what}: {value} is outside {bounds}")
    return value
