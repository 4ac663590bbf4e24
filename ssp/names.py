"""Closest-name suggestions for the messages that refuse an unknown name (a system, a
component, a variable, an output): "did you mean" and the list to choose from."""
from __future__ import annotations

import difflib

SHOWN = 40     # names listed at most in a message (then "... and N more")


def closest(name: str, candidates, n: int = 3) -> list[str]:
    """Up to ``n`` candidates closest to ``name``: case-insensitive equals first, then difflib's."""
    cands = list(dict.fromkeys(candidates))
    same = [c for c in cands if c.lower() == name.lower() and c != name]
    lower = {c.lower(): c for c in cands}
    near = [lower[m] for m in difflib.get_close_matches(name.lower(), list(lower), n=n, cutoff=0.6)]
    return list(dict.fromkeys(same + near))[:n]


def listing(names) -> str:
    """``names`` comma-separated, at most SHOWN of them."""
    names = list(names)
    more = f" ... and {len(names) - SHOWN} more" if len(names) > SHOWN else ""
    return ", ".join(names[:SHOWN]) + more


def unknown(what: str, name: str, candidates, where: str = "") -> str:
    """'unknown <what> <name>[ <where>]; did you mean X or Y? The <what>s: a, b, c'."""
    cands = list(candidates)
    near = closest(name, cands)
    hint = f"; did you mean {' or '.join(near)}?" if near else ""
    return f"unknown {what} {name!r}{(' ' + where) if where else ''}{hint} The {what}s: {listing(cands)}"


_ABBREVIATIONS = ("e.g", "i.e", "cf", "vs", "eq", "eqs", "fig", "figs", "no", "approx", "et al", "resp")


def first_sentence(text: str) -> str:
    """The first sentence of ``text``'s first paragraph, whole (its lines joined): up to the
    first full stop outside parentheses that ends a word (not an abbreviation such as e.g.),
    or the whole paragraph."""
    para = " ".join((text or "").strip().split("\n\n", 1)[0].split())
    depth = 0
    for i, ch in enumerate(para):
        depth += {"(": 1, ")": -1}.get(ch, 0)
        if ch != "." or depth > 0 or (i + 1 < len(para) and not para[i + 1].isspace()):
            continue
        word = para[:i].rsplit(" ", 1)[-1].lower().lstrip("(")
        if word in _ABBREVIATIONS:
            continue
        return para[:i + 1]
    return para
