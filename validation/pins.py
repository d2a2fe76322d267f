"""The versions the committed results were made with (``validation/constraints.txt``).

The constraints file is the one record of them: the README's install commands and
``.ci/run`` install through it (``pip -c``), the wheel carries it, and ``validate``
compares the installed MuJoCo with it (:func:`engine_note`).
"""

from __future__ import annotations

import re
from functools import cache
from importlib import resources

from halfcar_mj.provenance import library_versions

__all__ = ["pinned_versions", "engine_note"]

_PIN = re.compile(r"^\s*([A-Za-z0-9_.\-]+)\s*==\s*([^\s;#]+)")


@cache
def pinned_versions() -> dict[str, str]:
    """Distribution name (lower case) -> the exact version the committed results used."""
    text = resources.files("validation").joinpath("constraints.txt").read_text(encoding="utf-8")
    return {m.group(1).lower(): m.group(2) for line in text.splitlines() if (m := _PIN.match(line))}


def engine_note() -> str | None:
    """One ``note:`` line when the installed MuJoCo is not the committed results' one, else None."""
    pinned = pinned_versions().get("mujoco")
    installed = library_versions()["mujoco"]
    if pinned is None or installed == pinned:
        return None
    return (f"note: MuJoCo {installed} is installed; the committed results were made with MuJoCo {pinned} "
            f"(validation/constraints.txt), so numbers may differ from them (docs/versions.md)")
