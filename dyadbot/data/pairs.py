"""Seamless Interaction file ids and how participants pair up.

A file id is `V<vendor>_S<session>_I<interaction>_P<participant>`, e.g.
`V00_S0809_I00000582_P0947`; participant ids may carry a letter suffix (`P0844A`). The two
people of one conversation share `V_S_I` (the interaction key) and differ in `P`. A group of
one participant has no partner; a group of more than two is ambiguous (duplicated or merged
ids are a known fault of the release) and is skipped rather than guessed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

FILE_ID = re.compile(r"^(V\d+_S\d+_I\d+)_(P\d+[A-Za-z]*)$")


@dataclass(frozen=True, order=True)
class FileId:
    """A parsed participant file id."""

    interaction: str  # V.._S.._I..
    participant: str  # P.... (with any letter suffix)

    @property
    def text(self) -> str:
        return f"{self.interaction}_{self.participant}"


def parse_file_id(stem: str) -> FileId | None:
    """The file id of a file stem / tar member key, or None when it is not one."""
    m = FILE_ID.match(stem)
    return FileId(m.group(1), m.group(2)) if m else None


def group(ids: list[FileId]) -> dict[str, list[FileId]]:
    """Participants by interaction key, both sorted (duplicates removed)."""
    out: dict[str, list[FileId]] = {}
    for fid in sorted(set(ids)):
        out.setdefault(fid.interaction, []).append(fid)
    return out
