"""`LiveOptions`: everything a live run can be told, typed, built at the CLI's edge."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from dyadbot.bus.live_play import LiveBuses
from dyadbot.bus.play import PlayOptions
from dyadbot.live.generator import DEFAULT_PITCH_MARGIN_S


@dataclass(frozen=True)
class LiveOptions:
    rate_hz: float = 100.0
    delay_s: float | None = None  # fixed playout delay; None: adaptive (dyadbot.live.compute)
    compute_allowance_s: float = 0.03  # least share of the adaptive delay for compute
    max_allowance_s: float = 0.3  # most share of the adaptive delay for compute
    blend_s: float = 0.4  # idle ↔ motion blend
    queue_s: float = 5.0  # most goals a feed holds, in seconds
    pitch_margin_s: float = DEFAULT_PITCH_MARGIN_S
    play: PlayOptions = field(default_factory=PlayOptions)  # bus settings, calibration, faults
    telemetry_path: str | None = None
    telemetry_every_s: float = 1.0
    status: bool | None = None  # one-line status on stderr; None: when stderr is a terminal
    note: Callable[[str], None] | None = None  # one-line notes (default: stderr)
    view: bool = False
    web: tuple[str, int] | None = None  # (host, port) of the `--web` page (dyadbot.view.live)
    onsets: tuple[int, ...] = ()  # input samples whose answer latency is measured
    slow_step_s: float = 0.0  # tests: extra seconds per generator step (starved compute)
    on_started: Callable[[LiveBuses], None] | None = None  # tests: once the robots run
    max_s: float | None = None  # ease to rest after this many seconds
