"""What a conversion kept and dropped: per-unit results and the run's totals.

A *unit* is what one task converts: a Seamless interaction, a BEAT2 file, a HoCo folder.
Its `UnitResult` lists the clips it gave and the seconds it lost, each loss with a reason
(the summary heading) and, for a skipped input item, the one line printed for it. A unit's
seconds are recording time (an interaction counts once, not once per person). The same
result is stored in the ledger, so a resumed run reports what earlier runs did.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# reasons a converter gives for losing time (besides the SkipItem classes' own `reason`)
PARTNER_MISSING = "partner missing (one participant only)"
PARTNER_UNUSABLE = "partner unusable (skipped above)"
CROWDED = "more than two participants in one interaction"
LENGTHS_DIFFER = "the two people's lengths differ"
TAIL = "tail past the shorter person (trimmed)"
INVALID = "invalid frames (gap longer than --max-gap)"
TOO_SHORT = "valid piece shorter than --min-seconds"
SILENT = "silent audio"


@dataclass(frozen=True)
class ClipEntry:
    """One clip written (or found written) for a unit."""

    name: str
    seconds: float
    people: tuple[str, ...]

    def to_json(self) -> dict:
        return {"name": self.name, "seconds": round(self.seconds, 4), "people": list(self.people)}


@dataclass(frozen=True)
class Drop:
    """Seconds lost for one reason; `message` is the line printed for a skipped item."""

    reason: str
    seconds: float = 0.0
    message: str | None = None

    def to_json(self) -> dict:
        return {"reason": self.reason, "seconds": round(self.seconds, 4), "message": self.message}


@dataclass
class UnitResult:
    """What became of one unit."""

    key: str
    seconds: float = 0.0
    clips: list[ClipEntry] = field(default_factory=list)
    drops: list[Drop] = field(default_factory=list)
    figures: dict = field(default_factory=dict)  # e.g. bridged frames, words without times
    written: int = 0  # clips written by this run
    already: int = 0  # clips found complete from an earlier run
    done_before: bool = False  # the whole unit came from the ledger

    @property
    def kept(self) -> float:
        return sum(c.seconds for c in self.clips)

    def to_json(self) -> dict:
        return {"key": self.key, "seconds": round(self.seconds, 4),
                "clips": [c.to_json() for c in self.clips], "drops": [d.to_json() for d in self.drops],
                "figures": self.figures}

    @classmethod
    def from_json(cls, data: dict) -> UnitResult:
        clips = [ClipEntry(c["name"], float(c["seconds"]), tuple(c["people"])) for c in data["clips"]]
        drops = [Drop(d["reason"], float(d["seconds"]), d.get("message")) for d in data["drops"]]
        return cls(str(data["key"]), float(data["seconds"]), clips, drops, dict(data.get("figures", {})))


@dataclass
class Summary:
    """Totals over the units of one run (in the order they were converted)."""

    dataset: str
    unit_name: str = "unit"  # what one unit is: "interaction", "file", "folder"
    units: list[UnitResult] = field(default_factory=list)
    loose: list[Drop] = field(default_factory=list)  # skipped items that belong to no unit

    def add(self, result: UnitResult) -> None:
        self.units.append(result)

    def add_drop(self, drop: Drop) -> None:
        self.loose.append(drop)

    @property
    def clips(self) -> list[ClipEntry]:
        return [c for u in self.units for c in u.clips]

    @property
    def kept_seconds(self) -> float:
        return sum(u.kept for u in self.units)

    def dropped(self) -> dict[str, tuple[int, float]]:
        """reason → (items, seconds), largest loss first."""
        out: dict[str, list] = {}
        for d in [*self.loose, *(d for u in self.units for d in u.drops)]:
            entry = out.setdefault(d.reason, [0, 0.0])
            entry[0] += 1
            entry[1] += d.seconds
        return dict(sorted(((k, (v[0], v[1])) for k, v in out.items()), key=lambda kv: (-kv[1][1], kv[0])))

    def lines(self) -> list[str]:
        """The summary printed at the end of a run."""
        written = sum(u.written for u in self.units)
        already = sum(u.already for u in self.units)
        before = sum(u.done_before for u in self.units)
        dropped = self.dropped()
        lost = sum(s for _, s in dropped.values())
        out = [f"{self.dataset}: {len(self.units)} {self.unit_name}(s), {len(self.clips)} clip(s): "
               f"{written} written now, {already} already there ({before} {self.unit_name}(s) done by an "
               "earlier run)",
               f"kept {self.kept_seconds / 3600:.4f} h; dropped {lost / 3600:.4f} h"]
        out += [f"  {s / 3600:8.4f} h  {n:4d} x  {reason}" for reason, (n, s) in dropped.items()]
        return out

    def to_json(self) -> dict:
        return {"units": len(self.units), "unit": self.unit_name, "clips": len(self.clips),
                "kept_hours": round(self.kept_seconds / 3600, 6),
                "dropped": [{"reason": r, "items": n, "hours": round(s / 3600, 6)}
                            for r, (n, s) in self.dropped().items()],
                "figures": _sum_figures(self.units)}


def _sum_figures(units: list[UnitResult]) -> dict:
    total: dict[str, float] = {}
    for u in units:
        for k, v in u.figures.items():
            total[k] = total.get(k, 0) + v
    return dict(sorted(total.items()))
