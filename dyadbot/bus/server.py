"""The bus process: it owns the serial ports and runs the control loops, apart from its owner.

Started by `dyadbot.bus.client.BusClient` as `python -m dyadbot.bus.server --fd N --owner PID`,
in a session of its own (a terminal's Ctrl-C reaches only the owner, which forwards it). The
two talk over one socket, pickled messages in multiprocessing's framing:

- owner → bus process: ("open", SessionSpec) · ("start", plans, options) · ("put", robot,
  first, positions, tag) · ("origin", robot, t, slew) · ("close_feed", robot) · ("stop",
  mode, reason, interrupted) · ("hb",) · ("quit",)
- bus process → owner: ("opened", starts, warnings) · ("armed", t0, total_s) · ("error",
  exception) · ("control", SessionState) · ("status", t, {robot: ...}) · ("telemetry", t,
  {robot: ...}) · ("events", [...]) · ("answered", [...]) · ("done", results, feeds,
  warnings, SessionState)

A robot's status holds its commanded position `q` and the present positions of its last good
read, `present` (rad; None before the first) and `present_age_s` (how long before the status
it was read: it grows while reads fail; `dyadbot.bus.present`).

The owner is taken as gone when the socket reaches EOF (it died, however it died), when this
process's parent changes (it was re-parented), or — while the servos are armed — when
nothing, not even its heartbeat (every 0.1 s), has come for HEARTBEAT_TIMEOUT_S. Then every
robot holds (brakes to a standstill within its acceleration caps) and torque goes off, in
about 0.1–0.2 s. SIGTERM or SIGINT sent to this process itself does the same. Work for the
owner (status, telemetry, feed events) is sent from this thread only; the control threads
never block on the socket.
"""

from __future__ import annotations

import argparse
import os
import pickle
import signal
import sys
import time
from collections import deque
from multiprocessing.connection import Connection, wait

from dyadbot.bus import portlock
from dyadbot.bus.feed import GoalFeed, apply_remote_call
from dyadbot.bus.present import status_fields
from dyadbot.bus.session import BusSession
from dyadbot.bus.stop import HOLD
from dyadbot.bus.timerslack import request_realtime

POLL_S = 0.05  # the loop wakes at least this often; messages and signals wake it at once
HEARTBEAT_TIMEOUT_S = 1.0
DONE_WAIT_S = 10.0  # after the report: how long to wait for the owner's "quit"


def _picklable(e: BaseException | None) -> BaseException | None:
    if e is None:
        return None
    try:
        pickle.loads(pickle.dumps(e))
        return e
    except Exception:
        return RuntimeError(f"{type(e).__name__}: {e}")


class BusServer:
    def __init__(self, conn: Connection, owner_pid: int):
        self.conn, self.owner_pid = conn, owner_pid
        self.session: BusSession | None = None
        self.gone: str | None = None  # why the owner is taken as gone
        self.signalled: int | None = None
        self.failed = False  # open or start failed: reported, nothing runs
        self.quit = False
        self.last_heard = time.monotonic()
        self.done_at: float | None = None
        self.events: deque = deque()  # (robot, FeedEvent), appended by the control threads
        self.answers: deque = deque()  # (robot, tag, sent at)
        self.status_every: float | None = None
        self.telemetry_every: float | None = None
        self.next_status = self.next_telemetry = 0.0
        self.telemetry_first: dict[str, int] = {}
        self.last_state = None

    # --- the loop ---------------------------------------------------------------------------
    def run(self) -> int:
        self._wake_r, wake_w = os.pipe()
        os.set_blocking(wake_w, False)
        signal.set_wakeup_fd(wake_w)  # a signal wakes the loop (its handler only sets a flag)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        try:
            while not self._finished():
                self._receive()
                self._watch()
                s = self.session
                if s is not None and s.started:
                    self._forward()
                    if not s.alive() and self.done_at is None:
                        self._report()
        finally:
            if self.session is not None:
                self.session.close()
        return 0

    def _finished(self) -> bool:
        s = self.session
        if s is None or not s.started:
            return self.failed or self.quit or self.gone is not None
        if s.alive() or self.done_at is None:
            return False
        return self.quit or self.gone is not None or time.monotonic() - self.done_at > DONE_WAIT_S

    def _on_signal(self, signum, frame) -> None:
        self.signalled = signum  # acted on in the loop (a handler must not take locks)

    def _receive(self) -> None:
        if self.gone is not None:
            time.sleep(0.01)  # nobody to listen to: wait for the stop to finish
            return
        try:
            ready = wait([self.conn, self._wake_r], POLL_S)
            if self._wake_r in ready:
                os.read(self._wake_r, 512)
            if self.conn not in ready:
                return
            msg = self.conn.recv()
        except (EOFError, OSError):
            self._owner_gone("closed its connection (it died?)")
            return
        self.last_heard = time.monotonic()
        self._handle(msg)

    def _send(self, msg) -> None:
        if self.gone is not None:
            return
        try:
            self.conn.send(msg)
        except (OSError, ValueError):
            self._owner_gone("closed its connection (it died?)")

    # --- the owner's requests -------------------------------------------------------------------
    def _handle(self, msg) -> None:
        kind = msg[0]
        if kind == "hb":
            return
        if kind == "open":
            self._open(msg[1])
        elif kind == "start":
            self._start(msg[1], msg[2])
        elif kind == "quit":
            self.quit = True
            if self.session is not None and self.session.alive():
                self.session.control.request(HOLD, "the owner quit")
        elif kind == "stop":
            if self.session is not None:
                self.session.control.request(msg[1], msg[2])
                if msg[3]:
                    self.session.control.interrupted = True
        else:
            feed = self._feed(msg[1])
            if feed is not None:
                apply_remote_call(feed, msg)

    def _feed(self, name: str) -> GoalFeed | None:
        plan = self.session.plans.get(name) if self.session is not None else None
        return plan if isinstance(plan, GoalFeed) else None

    def _open(self, spec) -> None:
        self.session = BusSession(spec)
        try:
            starts = self.session.open()
        except BaseException as e:
            self.failed = True
            self._send(("error", _picklable(e)))
            return
        self._send(("opened", starts, self.session.bus_warnings))

    def _start(self, plans, options: dict) -> None:
        s = self.session
        self.status_every = options.get("status_every_s")
        self.telemetry_every = options.get("telemetry_every_s")
        if self.signalled is not None or self.gone is not None:
            self.failed = True  # asked to stop before anything moved
            s.close()
            self._send(("error", KeyboardInterrupt()))
            return
        try:
            t0 = s.start(plans, on_event=lambda name: (lambda ev: self.events.append((name, ev))),
                         on_answer=lambda name: (lambda tag, at: self.answers.append((name, tag, at))))
        except BaseException as e:
            self.failed = True
            self._send(("error", _picklable(e)))
            return
        if any(st.settings.realtime for st in s.streamers):
            # this thread takes the GIL too (messages, status): preempted while holding it by an
            # ordinary job, it would stall the real-time control threads; it only ever blocks
            request_realtime(5)
        self.next_status = self.next_telemetry = t0
        self.telemetry_first = {st.name: 0 for st in s.streamers}
        self._send(("armed", t0, s.total_s))

    # --- watching the owner ------------------------------------------------------------------
    def _watch(self) -> None:
        s = self.session
        running = s is not None and s.started and s.alive()
        if self.signalled is not None:
            name = signal.Signals(self.signalled).name
            self.signalled = None
            if running:
                s.control.interrupted = True
                s.control.request(HOLD, f"the bus process was sent {name}")
            elif s is None or not s.started:
                self.quit = True
        if self.gone is None and os.getppid() != self.owner_pid:
            self._owner_gone("exited")
        if (running and self.gone is None and
                time.monotonic() - self.last_heard > HEARTBEAT_TIMEOUT_S):
            self._owner_gone(f"sent nothing for {HEARTBEAT_TIMEOUT_S:g} s (hung or stopped?)")

    def _owner_gone(self, why: str) -> None:
        if self.gone is not None:
            return
        self.gone = why
        s = self.session
        if s is not None and s.started and s.alive():
            s.control.request(HOLD, f"the process feeding the bus process (pid {self.owner_pid}) {why}")

    # --- work for the owner ----------------------------------------------------------------------
    def _forward(self) -> None:
        s = self.session
        state = s.state
        if state != self.last_state:
            self.last_state = state
            self._send(("control", state))
        if self.events:
            batch = [self.events.popleft() for _ in range(len(self.events))]
            self._send(("events", batch))
        if self.answers:
            batch = [self.answers.popleft() for _ in range(len(self.answers))]
            self._send(("answered", batch))
        now = time.monotonic()
        if self.status_every and now >= self.next_status:
            self.next_status = now + self.status_every
            self._send(("status", now - s.t0, {st.name: self._status(st, now) for st in s.streamers}))
        if self.telemetry_every and now >= self.next_telemetry + self.telemetry_every:
            self.next_telemetry = now
            out = {}
            for st in s.streamers:
                out[st.name] = {**st.stats.window(self.telemetry_first[st.name]), **st.bus.counters.as_dict()}
                self.telemetry_first[st.name] = len(st.stats.starts)
            self._send(("telemetry", now - s.t0, out))

    def _status(self, st, now: float) -> dict:
        """One robot's status: the last second's figures, the commanded position `q`, and the
        present positions of the control loop's last good read with their age at `now`
        (`dyadbot.bus.present`: what the tick read anyway, no extra bus traffic)."""
        recent = st.stats.recent()
        out = {"recent": recent, "q": st.limiter.q.tolist(), "counters": st.bus.counters.as_dict(),
               **status_fields(st.last_read, st.jm.to_radians, now)}
        feed = self._feed(st.name)
        if feed is not None:
            out.update(feed=feed.stats.as_dict(), depth=feed.depth, starving=feed.starving)
        return out

    def _report(self) -> None:
        s = self.session
        self._forward()  # the last events and answers first
        results = s.results
        for r in results.values():
            r.error = _picklable(r.error)
        feeds = {n: p.stats.as_dict() for n, p in s.plans.items() if isinstance(p, GoalFeed)}
        self._send(("done", results, feeds, s.warnings, s.state))
        self.done_at = time.monotonic()
        if self.gone is not None:
            parts = [f"{n}: stopped ({r.stop_mode or '-'}), torque off on {len(r.torque_off)}/"
                     f"{len(r.torque_off) + len(r.unanswered)} servos" for n, r in results.items()]
            print(f"dyadbot bus process {os.getpid()}: the process that fed it (pid {self.owner_pid}) "
                  f"{self.gone}; " + "; ".join(parts), file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dyadbot.bus.server", description=__doc__.splitlines()[0])
    ap.add_argument("--fd", type=int, required=True, help="the socket to the owner")
    ap.add_argument("--owner", type=int, required=True, help="pid of the process that feeds this one")
    a = ap.parse_args(argv)
    portlock.set_owner(a.owner, portlock.command_line(a.owner))
    return BusServer(Connection(a.fd), a.owner).run()


if __name__ == "__main__":
    sys.exit(main())
