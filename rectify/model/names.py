"""Names of surfaces, textures and materials that are safe in file names, XML ids and MTL, and unique."""

from __future__ import annotations


def unique_name(name: str, used: set) -> str:
    """``name``, or ``name_2``, ``name_3``... if already in ``used`` (case-insensitive); adds it."""
    out, k = name, 1
    while out.lower() in used:
        k += 1
        out = f"{name}_{k}"
    used.add(out.lower())
    return out


def safe_name(text: str) -> str:
    """ASCII letters, digits, '-' and '_' only: usable in file names, XML ids and MTL."""
    s = "".join(ch if ch.isascii() and (ch.isalnum() or ch in "-_") else "_" for ch in str(text))
    return s.strip("_") or "surface"
