"""SI unit strings of the parameter tables -> FMI 2.0 BaseUnit exponents.

Grammar: products with '.', one optional '/' (the rest is the denominator),
parentheses, integer or decimal exponents written after the symbol
("m2", "Pa0.5", "s-1"); "1" is dimensionless.  A unit with a non-integer
base exponent (e.g. m2/(s.Pa0.5)) has no BaseUnit (FMI exponents are
integers) and is declared by name only.
"""
from __future__ import annotations

import re
from fractions import Fraction

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
SYMBOLS: dict[str, dict[str, int]] = {
    "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "A": {"A": 1}, "K": {"K": 1},
    "mol": {"mol": 1}, "cd": {"cd": 1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2}, "Pa": {"kg": 1, "m": -1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2}, "W": {"kg": 1, "m": 2, "s": -3},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1}, "Hz": {"s": -1}, "1": {},
}
_TOKEN = re.compile(r"\s*(?:(\()|(\))|(\.)|(/)|([A-Za-z]+|1)(-?\d+(?:\.\d+)?)?)")


def _parse(text: str) -> dict[str, Fraction]:
    pos, tokens = 0, []
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            raise ValueError(f"unit {text!r}: cannot read {text[pos:]!r}")
        tokens.append(m.groups())
        pos = m.end()
    out, i = _expr(tokens, 0, text)
    if i != len(tokens):
        raise ValueError(f"unit {text!r}: unexpected {text!r} after position {i}")
    return out


def _add(a, b, sign=1):
    r = dict(a)
    for k, v in b.items():
        r[k] = r.get(k, Fraction(0)) + sign * v
    return r


def _expr(tok, i, text):
    num, i = _term(tok, i, text)
    if i < len(tok) and tok[i][3]:
        den, i = _term(tok, i + 1, text)
        num = _add(num, den, -1)
    return num, i


def _term(tok, i, text):
    acc, i = _factor(tok, i, text)
    while i < len(tok) and tok[i][2]:
        f, i = _factor(tok, i + 1, text)
        acc = _add(acc, f)
    return acc, i


def _factor(tok, i, text):
    if i >= len(tok):
        raise ValueError(f"unit {text!r}: incomplete")
    lp, rp, dot, slash, sym, exp = tok[i]
    if lp:
        inner, i = _expr(tok, i + 1, text)
        if i >= len(tok) or not tok[i][1]:
            raise ValueError(f"unit {text!r}: missing ')'")
        return inner, i + 1
    if not sym or sym not in SYMBOLS:
        raise ValueError(f"unit {text!r}: unknown symbol {sym!r} (known: {', '.join(SYMBOLS)})")
    e = Fraction(exp) if exp else Fraction(1)
    return {k: v * e for k, v in SYMBOLS[sym].items()}, i + 1


def base_unit(text: str) -> dict[str, int] | None:
    """Integer exponents of the SI base units (zeros dropped), or None if one is fractional."""
    exps = {k: v for k, v in _parse(text).items() if v != 0}
    if any(v.denominator != 1 for v in exps.values()):
        return None
    return {k: int(v) for k, v in exps.items()}
