"""`dyadbot live` (two people talking → two robots moving with them) and `dyadbot devices`.

Bad input (no or two inputs, an unknown device or channel, a bad file, a port that does not
exist, a robot that does not answer) is one line and exit code 2, before anything moves. A
fault while running — the audio input lost, a bus fault — is one line after the robots were
stopped and torque went off: exit code 1. Ctrl-C holds, then torque off: 130.
"""

from __future__ import annotations

import sys
from pathlib import Path

from dyadbot.cli.common import command, number, robots_arg
from dyadbot.cli.hardware import EXIT_FAULT, PORT_HELP
from dyadbot.errors import InputError

# the shipped live model answers each step 2 frames before its audio ends (decision 24)
DEFAULT_MODEL = Path(__file__).resolve().parents[1] / "models" / "live"


def cmd_devices(args) -> int:
    from dyadbot.live.devices import input_devices

    devices = input_devices()
    if not devices:
        print("no audio input device found: PortAudio sees no microphone on this machine. Plug "
              "one in (a USB microphone, or a two-channel USB audio interface), or play a "
              "recording instead: dyadbot live --input-file conversation.wav --emulate")
        return 0
    print("audio inputs (* = default); pick with --device INDEX or part of the name, "
          "--channels A,B (1-based):")
    for d in devices:
        print(d.format())
    return 0


def _channels(spec: str | None, n_devices: int) -> list[int]:
    if spec is None:
        return [0] if n_devices == 2 else [0, 1]
    try:
        chans = [int(c) - 1 for c in spec.split(",") if c.strip()]
    except ValueError:
        raise InputError(f"--channels takes 1-based channel numbers, e.g. 1,2; got {spec!r}") from None
    if not 1 <= len(chans) <= 2 or any(c < 0 for c in chans):
        raise InputError(f"--channels takes one or two channel numbers from 1, e.g. 1,2; got {spec!r}")
    return chans


def _source(args):
    block_s = number(args.block_ms, "--block-ms", 1, 100) / 1000.0
    if bool(args.input_file) == bool(args.device):
        raise InputError("give one input: --input-file RECORDING (stereo: one person per channel), "
                         "or --device MIC (twice for two microphones; `dyadbot devices` lists them)")
    if args.input_file:
        from dyadbot.live.file_source import FileSource

        return FileSource(args.input_file, block_s=block_s,
                          merge_same_voice=not args.stereo_as_two)
    from dyadbot.live.devices import find_device, input_devices
    from dyadbot.live.microphone import MicrophoneSource

    if len(args.device) > 2:
        raise InputError("--device: give one two-channel device, or two devices (one per person)")
    devices = input_devices()
    chosen = [find_device(d, devices) for d in args.device]
    chans = _channels(args.channels, len(chosen))
    if len(chosen) == 2:
        if len(chans) == 1:
            chans = chans * 2
        people = list(zip(chosen, chans, strict=True))
    else:
        people = [(chosen[0], c) for c in chans]
    sr = int(number(args.samplerate, "--samplerate", 16000, 48000))
    return MicrophoneSource(people, sr=sr, block_s=block_s)


def cmd_live(args) -> int:
    from dataclasses import replace

    from dyadbot.bus.errors import BusFault
    from dyadbot.bus.play import PlayOptions
    from dyadbot.bus.streamer import StreamSettings
    from dyadbot.cli.hardware import fault_after_arg, parse_ports, print_outcome, require_port
    from dyadbot.generator import GenerationSettings, SamplingSettings, load_model
    from dyadbot.generator.sampling import DEFAULT_LISTENER_SCALE, MAX_LISTENER_SCALE
    from dyadbot.reachy.driver import DAEMON_RATE_HZ
    from dyadbot.seats import seat_keys
    from dyadbot.serial_path import is_daemon_address

    robots = robots_arg(args.robots)
    fault_after = fault_after_arg(args)
    names = tuple(r.name for r in robots)
    keys = seat_keys(names)  # two robots of one name are told apart by seat (NAME@SEAT)
    ports = parse_ports(args.port, names)
    for path in ports.values():
        require_port(path)
    missing = [k for k in keys if k not in ports]
    if missing and not args.emulate:
        raise InputError(f"no --port for {', '.join(missing)}: give --port ROBOT=WHERE per robot "
                         "(e.g. --port desk-dxl=/dev/ttyUSB0, --port reachy-mini=daemon://localhost:8000), "
                         "or --emulate for emulated buses")
    web = None
    if args.web:  # the extra and the port are checked before anything moves
        from dyadbot.cli.view_commands import _port
        from dyadbot.view.extra import require_viser
        from dyadbot.view.server import check_port

        require_viser()
        web = (args.web_host, _port(args.web_port))
        check_port(*web)
    daemons = any(is_daemon_address(p) for p in ports.values())
    rate = number(args.control_rate or (DAEMON_RATE_HZ if daemons else 100), "--control-rate", 20, 500)
    delay = None if args.delay_ms is None else number(args.delay_ms, "--delay-ms", 50, 5000) / 1000
    duration = None if args.duration is None else number(args.duration, "--duration", 0.5, 86400)
    telemetry = args.telemetry
    if telemetry and not (Path(telemetry).parent if str(Path(telemetry).parent) else Path(".")).is_dir():
        raise InputError(f"--telemetry {telemetry}: folder {Path(telemetry).parent} does not exist")
    model_dir = Path(args.model) if args.model else DEFAULT_MODEL
    if not args.model and not (DEFAULT_MODEL / "manifest.json").is_file():
        raise InputError(f"no live model is shipped ({DEFAULT_MODEL} is missing); pass --model DIR "
                         "(docs/training.md)")
    temperature = number(args.temperature, "--temperature", 0, 100)
    top_k = int(number(args.top_k, "--top-k", 0, 1_000_000))
    scale = (DEFAULT_LISTENER_SCALE if args.listener_scale is None
             else number(args.listener_scale, "--listener-scale", 0, MAX_LISTENER_SCALE))
    settings = GenerationSettings(SamplingSettings(temperature, top_k, int(args.seed), scale))
    source = _source(args)
    model = load_model(model_dir)

    from dyadbot.bus.emulator import BusEmulator
    from dyadbot.live.loop import LiveOptions, run_live

    emulators = []
    try:
        for key, r in zip(keys, robots, strict=True):
            if key not in ports:
                emu = BusEmulator.for_robot(r).start()
                emulators.append(emu)
                ports[key] = emu.path
        quiet = bool(args.quiet)
        if not quiet:
            where = ", ".join(f"{n}={p}{' (emulated)' if n in missing else ''}" for n, p in ports.items())
            print(f"live: {source.description} → {where}; Ctrl-C stops (hold, torque off)",
                  file=sys.stderr)
        play = PlayOptions(settings=StreamSettings(realtime=bool(args.realtime),
                                                   fault_after_s=fault_after),
                           stop_others_on_fault=not args.no_stop_other, status=False,
                           timeout_ms=args.timeout_ms, retries=args.retries)
        opts = LiveOptions(rate_hz=rate, delay_s=delay, play=replace(play),
                           telemetry_path=telemetry, status=False if quiet else None,
                           view=bool(args.view), web=web, max_s=duration)
        try:
            if web is not None:  # viser prints a banner and a goodbye on stdout
                import contextlib
                import io

                with contextlib.redirect_stdout(io.StringIO()):
                    report = run_live(source, model, robots, ports, settings, opts)
            else:
                report = run_live(source, model, robots, ports, settings, opts)
        except BusFault as e:  # found while arming; torque is off again
            print(f"error: {e}", file=sys.stderr)
            return EXIT_FAULT
    finally:
        for e in emulators:
            e.stop()
    lost = report.audio_error and (f"audio input lost ({report.audio_error}); the robots eased "
                                   "to rest and torque is off — check the microphone and its cable")
    return print_outcome(report, quiet, lost or None)


def register(sub) -> None:
    command(sub, "devices", "List the audio input devices (microphones) PortAudio can open.",
            "dyadbot devices", cmd_devices)

    p = command(sub, "live", "Two people talking → two robots moving with them, in real time.",
                "dyadbot live --input-file conversation.wav --emulate\n"
                "  dyadbot live --device 'USB Audio' --channels 1,2 --port desk-dxl=/dev/ttyUSB0 "
                "--port desk-sts=/dev/ttyUSB1", cmd_live)
    p.add_argument("--robots", default="desk-dxl,desk-sts",
                   help="robot of person A, then of person B (default desk-dxl,desk-sts)")
    p.add_argument("--port", action="append", metavar="ROBOT=WHERE", help=PORT_HELP)
    p.add_argument("--emulate", action="store_true",
                   help="robots without --port run on emulated servo buses")
    p.add_argument("--view", action="store_true", help="MuJoCo's viewer (needs a display)")
    p.add_argument("--web", action="store_true",
                   help="serve a web page of the robots' commanded positions and who speaks "
                        "(the view extra; docs/viewer.md)")
    p.add_argument("--web-host", default="127.0.0.1", help="address of the --web page (default 127.0.0.1)")
    p.add_argument("--web-port", default="8080", help="port of the --web page (default 8080)")
    p.add_argument("--input-file", help="play a recording at real-time pace instead of microphones "
                                        "(stereo: A left, B right; mono: A talks, B listens)")
    p.add_argument("--stereo-as-two", action="store_true",
                   help="with --input-file: A = left, B = right even when both channels carry the "
                        "same voice")
    p.add_argument("--device", action="append", metavar="MIC",
                   help="input device by index or part of its name (twice: one per person)")
    p.add_argument("--channels", help="1-based channel of A,B on the device (default 1,2; with two "
                                      "devices: the channel on each, default 1)")
    p.add_argument("--samplerate", default="16000", help="microphone sample rate (default 16000)")
    p.add_argument("--block-ms", default="10", help="audio block (default 10 ms)")
    p.add_argument("--model", help="model folder (default: dyadbot/models/live/, the shipped model "
                   "that answers early; dyadbot/models/default/ hears each step to its end)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--temperature", default="1.0")
    p.add_argument("--top-k", default="0")
    p.add_argument("--listener-scale", default=None, metavar="S",
                   help="draw the listener's streams at --temperature × S (0–2; default: the "
                        "generator's, docs/generator.md \"Sampling\")")
    p.add_argument("--delay-ms", default=None,
                   help="playout delay, sound → its motion (default: what the model needs + 50 ms)")
    p.add_argument("--duration", default=None, help="stop (ease to rest) after this many seconds")
    p.add_argument("--control-rate", default=None,
                   help="control loop rate in Hz (default 100 on serial buses, 50 through Reachy Mini "
                        "daemons: their own control loop's rate)")
    p.add_argument("--telemetry", help="write telemetry as JSON lines to this file")
    p.add_argument("--no-stop-other", action="store_true",
                   help="a fault on one robot stops only that robot (default: both)")
    p.add_argument("--realtime", action="store_true",
                   help="control threads at real-time priority (needs root or CAP_SYS_NICE)")
    p.add_argument("--timeout-ms", type=float, default=None, help="bus reply timeout (default robot.toml)")
    p.add_argument("--retries", type=int, default=None, help="read retries per tick (default robot.toml)")
    p.add_argument("--fault-after-ms", default=None,
                   help="no valid position read for this long stops the robots (default 150)")
    p.add_argument("--quiet", action="store_true", help="no status line and summary")
