"""Rule events: one row per event in events.csv, so every rule can be measured."""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

from dyadbot.atomic import atomic_output

KINDS = ("speech_onset", "gesture_stroke", "nod", "backchannel", "smile", "turn_start",
         "turn_end", "phrase_end", "low_pitch_region")
COLUMNS = ("time", "person", "role", "kind", "value", "emotion", "rule")


@dataclass(frozen=True)
class Event:
    """One rule event.

    time: seconds from the clip start; person: 0 or 1; role: "speaker" or "listener" (who
    holds the floor at that moment, from that person's point of view); kind: one of KINDS;
    value: a number or token (see docs/corpus.md); emotion: the emotion of the utterance the
    event belongs to; rule: the rule that made it.
    """

    time: float
    person: int
    role: str
    kind: str
    value: str
    emotion: str
    rule: str

    def row(self) -> list[str]:
        return [f"{self.time:.4f}", str(self.person), self.role, self.kind, self.value,
                self.emotion, self.rule]


def sort_events(events: list[Event]) -> list[Event]:
    return sorted(events, key=lambda e: (round(e.time, 4), e.person, KINDS.index(e.kind), e.rule))


def events_csv(events: list[Event]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for e in sort_events(events):
        w.writerow(e.row())
    return buf.getvalue()


def write_events(path: Path, events: list[Event]) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(events_csv(events), encoding="utf-8")


def read_events(path: Path) -> list[Event]:
    """Rows of an events.csv as Events (extra columns are ignored)."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    return [Event(float(r["time"]), int(r["person"]), r.get("role", ""), r["kind"], r.get("value", ""),
                  r.get("emotion", ""), r.get("rule", "")) for r in rows]
