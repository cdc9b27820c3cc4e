"""Search keys for names: accents and case do not matter (``"Žiga"`` matches ``"ziga"``).

Built on the standard library (Unicode decomposition) rather than a transliteration
package, so it adds no dependency and no licence question; letters that do not decompose
(``ł``, ``ø``, ``đ`` ...) are mapped by a small table.
"""

from __future__ import annotations

import unicodedata

__all__ = ["search_key"]

# Latin letters with a stroke or a ligature have no Unicode decomposition.
_EXTRA = str.maketrans({
    "ł": "l", "Ł": "l", "ø": "o", "Ø": "o", "đ": "d", "Đ": "d", "ð": "d", "Ð": "d",
    "þ": "th", "Þ": "th", "æ": "ae", "Æ": "ae", "œ": "oe", "Œ": "oe", "ı": "i",
    "ħ": "h", "Ħ": "h", "ŧ": "t", "Ŧ": "t",
})


def search_key(text: str | None) -> str | None:
    """The form of ``text`` that searches compare: without accents, case-folded, inner
    white space collapsed.

    Parameters
    ----------
    text : str or None
        A name as entered.

    Returns
    -------
    str or None
        None for None.

    Examples
    --------
    >>> search_key("Žiga  Šimenc")
    'ziga simenc'
    >>> search_key("Łukasz Müller-Straße")
    'lukasz muller-strasse'
    """
    if text is None:
        return None
    decomposed = unicodedata.normalize("NFKD", text.translate(_EXTRA))
    bare = "".join(ch for ch in decomposed if not unicodedata.combining(ch))
    return " ".join(bare.casefold().split())
