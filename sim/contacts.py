"""Sort recorded contacts into categories and summarise them per geom pair."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.scene import Scene

SELF, ROBOT_ROBOT, ROBOT_TABLE, OTHER = "self", "robot-robot", "robot-table", "other"
CATEGORIES = (SELF, ROBOT_ROBOT, ROBOT_TABLE, OTHER)


@dataclass(frozen=True)
class PairContact:
    geoms: tuple[str, str]
    first_time: float  # s from the start
    ticks: int  # samples at which the pair touched

    def to_json(self) -> dict:
        return {"geoms": list(self.geoms), "first_time_s": self.first_time, "ticks": self.ticks}


@dataclass(frozen=True)
class ContactSummary:
    """Contacts of one category: when they began, for how many samples, which geoms."""

    category: str
    first_time: float
    ticks: int  # samples with at least one contact of this category
    pairs: tuple[PairContact, ...]

    def to_json(self) -> dict:
        return {"category": self.category, "first_time_s": self.first_time, "ticks": self.ticks,
                "pairs": [p.to_json() for p in self.pairs]}


def categorise(scene: Scene, geoms: np.ndarray) -> np.ndarray:
    """Category index (into CATEGORIES) of each (K, 2) geom pair."""
    a, b = scene.geom_seat[geoms[:, 0]], scene.geom_seat[geoms[:, 1]]
    robot_a, robot_b = a >= 0, b >= 0
    cat = np.full(len(geoms), CATEGORIES.index(OTHER))
    cat[robot_a & robot_b & (a == b)] = CATEGORIES.index(SELF)
    cat[robot_a & robot_b & (a != b)] = CATEGORIES.index(ROBOT_ROBOT)
    cat[(robot_a & (b == -1)) | (robot_b & (a == -1))] = CATEGORIES.index(ROBOT_TABLE)
    return cat


def summarise(scene: Scene, tick: np.ndarray, geoms: np.ndarray, times: np.ndarray) -> tuple[ContactSummary, ...]:
    """One summary per category that occurred, categories in CATEGORIES order."""
    if len(tick) == 0:
        return ()
    cat = categorise(scene, geoms)
    pair = np.sort(geoms, axis=1)
    out = []
    for c, name in enumerate(CATEGORIES):
        sel = cat == c
        if not sel.any():
            continue
        t, p = tick[sel], pair[sel]
        # unique (pair, tick) rows, then per pair: first tick and number of ticks
        rows = np.unique(np.column_stack([p, t]), axis=0)
        keys, inverse, counts = np.unique(rows[:, :2], axis=0, return_inverse=True, return_counts=True)
        first = np.full(len(keys), np.iinfo(np.int64).max)
        np.minimum.at(first, inverse.reshape(-1), rows[:, 2])
        order = np.lexsort((-counts, first))
        pairs = tuple(
            PairContact((scene.geom_name(keys[k, 0]), scene.geom_name(keys[k, 1])),
                        float(times[first[k]]), int(counts[k]))
            for k in order
        )
        out.append(ContactSummary(name, float(times[t.min()]), int(len(np.unique(t))), pairs))
    return tuple(out)
