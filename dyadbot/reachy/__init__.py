"""Reachy Mini robots driven through their own daemons (`reachy-mini-daemon`, issue 12).

A Reachy Mini's servo bus belongs to its daemon, so dyadbot drives it through the daemon's
REST API and SDK WebSocket instead of a serial port: `--port reachy-mini=daemon://HOST:PORT`
(docs/reachy-mini.md). Modules: `address` (the `daemon://` form), `daemon_client` (REST and
WebSocket I/O), `targets` (dyadbot's targets ↔ the daemon's), `driver` (one robot's control
loop on the servo buses' rules), `session` (the robots of a run on one clock), `play`
(`dyadbot.drive.play_trajectory` on daemons), `live` (`dyadbot live` on daemons), `guard`
(motors off if dyadbot itself is killed). Nothing here is imported until a daemon is named.
"""
