"""The "did you mean" hint of a message that refuses an unknown name: the known names closest to it (difflib's
ratio of at least 0.6), else the first known name that contains it, so a field typed short (`lr` for `lr_min`)
is still pointed at.

    raise ValueError(f"unknown environment {name!r}{did_you_mean(name, ENVIRONMENTS, n=2)} (known: ...)")
    # unknown environment 'metawrld'; did you mean 'metaworld'? (known: ...)
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def did_you_mean(name: object, known: Iterable[str], n: int = 1) -> str:
    """`; did you mean 'a', 'b'?` naming up to `n` of `known` closest to `name`; "" when none is close."""
    known = list(known)
    name = str(name)
    close = difflib.get_close_matches(name, known, n=n) or [k for k in known if name in k][:1]
    return f"; did you mean {', '.join(map(repr, close))}?" if close else ""
