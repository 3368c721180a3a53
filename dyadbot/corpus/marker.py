"""What a clip may train: its roles and which motion parts carry real data (from clip.json).

`dyadbot data` writes a clip.json beside every clip (docs/data.md): `"roles"` (`["dyad"]`,
or `["speaker"]` with `"speaker_only": true` for BEAT2) and `"streams"` `{body, hands, face}`
(Seamless: `"face": false`, its expressions are zeros). The trainers read it as a
`ClipMarker`:
  - a speaker-only clip has one person and no listener: it never gives listener windows,
    and in the chain transformer its listener tokens are absent (masked out of the loss);
  - a part marked false trains no stream of that part (its tokens are absent too).
A clip without clip.json (the synthetic corpus, folders laid out by hand) is `PLAIN`: every
role and part, exactly as before markers were read.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from dyadbot.errors import InputError
from dyadbot.modelformat.parts import PARTS, Stream

MARKER_FILE = "clip.json"
ROLE_PEOPLE = {"dyad": 2, "speaker": 1}  # clip.json role → people the motion must hold


class ClipMarkerError(InputError):
    """A clip.json that cannot be used; the message says what is wrong (the clip is skipped)."""


@dataclass(frozen=True)
class ClipMarker:
    """A clip's roles and the parts that carry real data."""

    speaker_only: bool = False
    parts: frozenset[str] = frozenset(PARTS)

    def carries(self, st: Stream) -> bool:
        """Does this clip hold real data for stream `st` (its role exists, its part is real)?"""
        return st.part in self.parts and not (self.speaker_only and st.role == "listener")


PLAIN = ClipMarker()
SPEAKER_ONLY = ClipMarker(speaker_only=True)


def marker_for_roles(roles: tuple[str, ...]) -> ClipMarker:
    """The marker of a loader's roles (`CorpusClip.roles`): ("speaker",) is speaker-only."""
    return SPEAKER_ONLY if tuple(roles) == ("speaker",) else PLAIN


def read_marker(folder: Path, n_people: int) -> ClipMarker:
    """The marker of a clip folder: `PLAIN` without clip.json, else what clip.json says.

    Raises ClipMarkerError when clip.json is unreadable, malformed, or disagrees with the
    motion's number of people.
    """
    path = Path(folder) / MARKER_FILE
    if not path.is_file():
        return PLAIN
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ClipMarkerError(f"{MARKER_FILE} is not readable JSON ({type(e).__name__})") from None
    if not isinstance(data, dict):
        raise ClipMarkerError(f"{MARKER_FILE} must hold a JSON object")
    roles = data.get("roles", ["dyad"])
    if not (isinstance(roles, list) and len(roles) == 1 and roles[0] in ROLE_PEOPLE):
        raise ClipMarkerError(f'{MARKER_FILE} "roles" must be ["dyad"] or ["speaker"], not {roles!r}')
    speaker_only = roles == ["speaker"]
    if data.get("speaker_only", speaker_only) is not speaker_only:
        raise ClipMarkerError(f'{MARKER_FILE} "speaker_only" must be true exactly when "roles" is '
                              f'["speaker"] (roles {roles!r}, speaker_only {data.get("speaker_only")!r})')
    if n_people != ROLE_PEOPLE[roles[0]]:
        raise ClipMarkerError(f'{MARKER_FILE} says roles {roles!r}, which needs {ROLE_PEOPLE[roles[0]]} '
                              f"person(s), but motion.npz holds {n_people}")
    streams = data.get("streams", {})
    if not isinstance(streams, dict) or any(k not in PARTS or not isinstance(v, bool)
                                            for k, v in streams.items()):
        raise ClipMarkerError(f'{MARKER_FILE} "streams" must map {", ".join(PARTS)} to true or '
                              f"false, not {streams!r}")
    parts = frozenset(p for p in PARTS if streams.get(p, True))
    return ClipMarker(speaker_only, parts)
