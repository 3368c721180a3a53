"""`GoalFeed`: a plan for `RobotStreamer.run` that is filled while the robot moves.

Live motion arrives a window at a time from another thread (`put`), into a bounded queue of
upcoming goals. Goal i is due at `origin + i·dt` (wall clock): one goal per control tick, at
a fixed delay after the sound it answers, so motion is never played faster than it was made.
Every tick the control loop asks for its target (`target(k)`):

- the startup ticks play a minimum-jerk move from the read positions to the idle pose;
- a tick whose goal is queued plays it; goals whose tick has passed are dropped (never
  played late, never bunched up: nothing bursts when compute falls behind);
- a tick whose goal is missing (compute behind, or no motion yet) blends, over `blend_s`,
  from the last goal to a calm idle motion around the rest pose, and back to the motion
  when goals come again; a gap that lasts `announce_s` is an event ("idle", then
  "resumed" when it caught up); shorter gaps are only counted. A gap counts from the first
  goal that played or came late, so compute that is behind from the very first goal is
  announced too.

The streamer still passes every target through its limiter, so the caps hold whatever the
feed asks. `close()` marks the end: once the last goal has played the run ends (ease to rest,
torque off), as at the end of a trajectory.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from dyadbot.bus.profile import min_jerk


@dataclass(frozen=True)
class FeedEvent:
    t: float  # monotonic seconds
    kind: str  # "idle" (compute fell behind: blending to idle motion) or "resumed"
    detail: str


@dataclass
class FeedStats:
    goals_in: int = 0
    goals_played: int = 0
    goals_late: int = 0  # dropped: they came after their tick
    goals_repeated: int = 0  # played twice while the delay grew
    goals_overflow: int = 0  # dropped: the queue was full
    idle_ticks: int = 0  # ticks without a goal after motion had started
    idle_episodes: int = 0  # stretches of ticks without a goal
    idle_announced: int = 0  # of those, the ones that lasted `announce_s` (an "idle" event)
    lead_s: list[float] = field(default_factory=list)  # per chunk: due time of its first goal − arrival

    def as_dict(self) -> dict:
        lead = np.array(self.lead_s[-1000:]) * 1e3
        return {"goals_in": self.goals_in, "goals_played": self.goals_played,
                "goals_late": self.goals_late,
                "goals_repeated": self.goals_repeated, "goals_overflow": self.goals_overflow,
                "idle_ticks": self.idle_ticks, "idle_episodes": self.idle_episodes,
                "idle_announced": self.idle_announced,
                "lead_min_ms": round(float(lead.min()), 1) if lead.size else None,
                "lead_p50_ms": round(float(np.median(lead)), 1) if lead.size else None}


def _smoothstep(a: float) -> float:
    return a * a * (3.0 - 2.0 * a)


class GoalFeed:
    def __init__(self, startup: np.ndarray, idle: Callable[[float], np.ndarray], dt: float,
                 capacity: int = 1000, blend_s: float = 0.4, announce_s: float = 0.1,
                 on_event: Callable[[FeedEvent], None] | None = None,
                 on_answer: Callable[[object, float], None] | None = None):
        self.startup = np.asarray(startup, float)
        self.start = len(self.startup)
        self.vstartup = np.vstack([np.zeros((1, self.startup.shape[1])),
                                   np.diff(self.startup, axis=0) / dt])
        self.idle, self.dt = idle, float(dt)
        self.capacity, self.blend_s, self.announce_s = int(capacity), float(blend_s), float(announce_s)
        self.on_event, self.on_answer = on_event, on_answer
        self.stats = FeedStats()
        self.events: list[FeedEvent] = []
        self._lock = threading.Lock()
        self._goals: deque[tuple[int, np.ndarray]] = deque()
        self._chunks: deque[list] = deque()  # [first, end, tag, answered]
        self._cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._answers: dict[int, object] = {}  # tick → tag whose first played goal it carries
        self._clock_t0: float | None = None
        self._origin: float | None = None  # wall time goal 0 is due
        self._origin_target: float | None = None
        self._slew: float | None = None
        self._played = -1  # index of the last goal played
        self._closed = False
        self._last_index: int | None = None  # highest goal index received
        self._current = -(10**9)  # goal index of the latest tick asked for
        self._k_last: int | None = None
        self._q_last: np.ndarray | None = None
        self._alpha = 0.0
        self._hold: np.ndarray | None = None
        self._started = False  # a goal has played or come late (motion was due)
        self._starved_since: int | None = None  # tick the present gap began
        self._announced = False

    @classmethod
    def startup_to_idle(cls, q_start: np.ndarray, idle: Callable[[float], np.ndarray],
                        startup_s: float, dt: float, **kw) -> GoalFeed:
        n0 = max(1, int(math.ceil(startup_s / dt)))
        pos = min_jerk(q_start, idle(n0 * dt), n0 * dt, np.arange(n0) * dt)
        return cls(pos, idle, dt, **kw)

    # --- the producer's side -------------------------------------------------------------
    def bind_clock(self, t0: float) -> None:
        """The control clock's start (tick k is due at t0 + k·dt)."""
        self._clock_t0 = float(t0)

    def set_origin(self, t: float, slew: float | None = None) -> None:
        """Goal 0 is due at wall time `t` (monotonic seconds). With `slew` (seconds per
        second, e.g. 0.02) the due times move there gradually — the motion plays that much
        slower or faster meanwhile (a goal is repeated or skipped now and then) — instead of
        jumping."""
        with self._lock:
            if self._origin is None or slew is None:
                self._origin = self._origin_target = float(t)
            else:
                self._origin_target = float(t)
            self._slew = slew

    def due(self, index: int) -> float | None:
        return None if self._origin is None else self._origin + index * self.dt

    def put(self, first: int, positions: np.ndarray, tag: object = None) -> int:
        """Queue goals first, first+1, … ; returns how many were taken (late or overflowing
        goals are dropped and counted)."""
        q = np.asarray(positions, float)
        now = time.monotonic()
        with self._lock:
            self.stats.goals_in += len(q)
            due = self.due(first)
            if due is not None and len(q):
                self.stats.lead_s.append(due - now)
                del self.stats.lead_s[:-5000]
            taken = 0
            for j, row in enumerate(q):
                i = first + j
                if i <= self._current:
                    self.stats.goals_late += 1
                    self._started = True  # motion was due: a gap from here on is idle
                elif len(self._goals) >= self.capacity:
                    self.stats.goals_overflow += 1
                else:
                    self._goals.append((i, row))
                    taken += 1
            if len(q):
                self._last_index = first + len(q) - 1 if self._last_index is None else max(
                    self._last_index, first + len(q) - 1)
                if tag is not None:
                    self._chunks.append([first, first + len(q), tag, False])
            return taken

    def close(self) -> None:
        """No more goals will come."""
        with self._lock:
            self._closed = True

    @property
    def starving(self) -> bool:
        """Ticks are passing without goals (after motion had started)."""
        return self._starved_since is not None

    @property
    def depth(self) -> int:
        return len(self._goals)

    # --- the control loop's side (the Plan interface) ------------------------------------
    @property
    def n_ticks(self) -> int | None:
        return None

    def _index(self, k: int) -> int | None:
        if self._origin is None or self._clock_t0 is None:
            return None
        return int(round((self._clock_t0 + k * self.dt - self._origin) / self.dt))

    def _follow_origin(self, k: int) -> None:
        if self._slew is None or self._origin_target == self._origin:
            return
        ticks = 1 if self._k_last is None else max(1, k - self._k_last)
        step = self._slew * self.dt * ticks
        d = self._origin_target - self._origin
        self._origin += max(-step, min(step, d))

    @property
    def delay_origin(self) -> float | None:
        """The due time of goal 0 now in force (it follows `set_origin` at its slew)."""
        return self._origin

    def ended(self, k: int) -> bool:
        with self._lock:
            if not self._closed or k < self.start:
                return False
            if self._last_index is None:
                return True
            i = self._index(k)
            return i is not None and i > self._last_index

    def target(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        with self._lock:
            if k in self._cache:
                return self._cache[k]
            if k < self.start:
                out = (self.startup[k], self.vstartup[k])
                self._q_last, self._k_last = self.startup[k], k
            else:
                out = self._live_target(k)
            self._cache[k] = out
            for old in [x for x in self._cache if x < k - 4]:
                del self._cache[old]
            for old in [x for x in self._answers if x < k - 50]:  # never sent (a stop)
                del self._answers[old]
            return out

    def _live_target(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        self._follow_origin(k)
        i = self._index(k)
        goal = None
        if i is not None and i == self._played and self._hold is not None:
            goal = self._hold  # the delay grew by a tick: this goal plays once more
            self.stats.goals_repeated += 1
        elif i is not None:
            self._current = max(self._current, i)
            while self._goals and self._goals[0][0] < i:
                self._goals.popleft()
                self.stats.goals_late += 1
                self._started = True
            if self._goals and self._goals[0][0] == i:
                goal = self._goals.popleft()[1]
                self._played = i
            while self._chunks and self._chunks[0][1] <= i:
                self._chunks.popleft()
            if goal is not None and self._chunks and self._chunks[0][0] <= i and not self._chunks[0][3]:
                self._chunks[0][3] = True
                self._answers[k] = self._chunks[0][2]
        elapsed = self.dt * (1 if self._k_last is None else max(1, k - self._k_last))
        step = elapsed / max(self.blend_s, 1e-9)
        now = time.monotonic()
        if goal is not None:
            self.stats.goals_played += 1
            self._alpha = min(1.0, self._alpha + step)
            self._hold = goal
            if self._starved_since is not None:
                if self._announced:
                    self._event(now, "resumed", f"caught up: motion resumed after "
                                f"{(k - self._starved_since) * self.dt:.2f} s")
                self._starved_since = None
            self._started = True
        else:
            self._alpha = max(0.0, self._alpha - step)
            if self._started and not (self._closed and self._last_index is not None
                                      and i is not None and i > self._last_index):
                self.stats.idle_ticks += 1
                if self._starved_since is None:
                    self._starved_since = k
                    self._announced = False
                    self.stats.idle_episodes += 1
                gap = (k - self._starved_since + 1) * self.dt
                if not self._announced and gap >= self.announce_s - 1e-9:
                    self._announced = True
                    self.stats.idle_announced += 1
                    self._event(now, "idle", "compute fell behind: no motion for "
                                f"{gap * 1e3:.0f} ms; blending to the idle motion")
        idle = np.asarray(self.idle(k * self.dt), float)
        base = goal if goal is not None else (self._hold if self._hold is not None else idle)
        w = _smoothstep(self._alpha)
        q = w * base + (1.0 - w) * idle
        v = np.zeros_like(q) if self._q_last is None else (q - self._q_last) / elapsed
        self._q_last, self._k_last = q, k
        return q, v

    def sent(self, k: int, at: float) -> None:
        tag = self._answers.pop(k, None)
        if tag is not None and self.on_answer is not None:
            self.on_answer(tag, at)

    def _event(self, now: float, kind: str, detail: str) -> None:
        ev = FeedEvent(now, kind, detail)
        self.events.append(ev)
        if self.on_event is not None:
            self.on_event(ev)


def apply_remote_call(feed: GoalFeed, msg: tuple) -> None:
    """A call of a `RemoteFeed` (`dyadbot.bus.live_play`: the producer's side, in another
    process or thread), made on the feed it stands for: ("put", name, first, positions, tag),
    ("origin", name, t, slew) or ("close_feed", name); any other kind is ignored."""
    kind = msg[0]
    if kind == "put":
        feed.put(msg[2], msg[3], tag=msg[4])
    elif kind == "origin":
        feed.set_origin(msg[2], msg[3])
    elif kind == "close_feed":
        feed.close()
