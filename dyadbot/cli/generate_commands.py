"""Sub-commands that generate motion from conversation audio: `generate` and `run`."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from dyadbot.cli.common import (
    command,
    output_dir,
    output_path,
    rate_arg,
    render_outputs,
    robots_arg,
    run_check,
    size_arg,
    video_view_arg,
)
from dyadbot.cli.hardware import PORT_HELP, finish_on_hardware
from dyadbot.errors import InputError

DEFAULT_MODEL = Path(__file__).resolve().parents[1] / "models" / "default"
EXAMPLE = Path(__file__).resolve().parents[1] / "examples"


# --- shared steps --------------------------------------------------------------------------

def _model_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    if (DEFAULT_MODEL / "manifest.json").is_file():
        return DEFAULT_MODEL
    raise InputError(f"no default model is shipped yet ({DEFAULT_MODEL} is missing); train and "
                     "export one as in docs/training.md (`dyadbot corpus synth` → `dyadbot train "
                     "...` → `dyadbot export ... -o MODEL`) and pass --model MODEL")


def _settings(args, model):
    from dyadbot.generator import GenerationSettings, SamplingSettings, style_vector
    from dyadbot.generator.engine import guidance_problem, strength_problem
    from dyadbot.generator.sampling import DEFAULT_LISTENER_SCALE

    scale = getattr(args, "listener_scale", None)
    sampling = SamplingSettings(float(args.temperature), int(args.top_k), int(args.seed),
                                DEFAULT_LISTENER_SCALE if scale is None else float(scale))
    style = style_vector(model, args.style_from) if args.style_from else None
    settings = GenerationSettings(sampling=sampling, style=style,
                                  variance=not getattr(args, "no_variance", False),
                                  voice=not getattr(args, "keep_voice", False))
    # the edit's two knobs: each needs a style to push towards and its own range
    for flag, field, problem_of in (("--style-guidance", "style_guidance", guidance_problem),
                                    ("--style-strength", "style_strength", strength_problem)):
        value = getattr(args, field, None)
        if value is None:
            continue
        if not args.style_from:
            raise InputError(f"{flag} needs --style-from WAV (the style to push towards)")
        if problem := problem_of(value):
            raise InputError(f"{flag} {problem}")
        settings = dataclasses.replace(settings, **{field: float(value)})
    return settings


def _conversation(args):
    from dyadbot.generator import load_conversation

    if len(args.conversation) > 2:
        raise InputError("give one conversation file (stereo or mono) or two mono files (A B)")
    audio = args.conversation[0] if len(args.conversation) == 1 else args.conversation
    return load_conversation(audio, turns=args.turns, words=(args.words_a, args.words_b),
                             merge_same_voice=not getattr(args, "stereo_as_two", False))


def _generate(args):
    """Model + conversation → DyadMotion, with a progress bar on stderr."""
    from tqdm import tqdm

    from dyadbot.generator import generate, load_model

    model = load_model(_model_dir(args.model))
    conv = _conversation(args)
    settings = _settings(args, model)
    steps = -(-conv.n_frames // model.window)
    with tqdm(total=steps, unit="step", desc="generate", disable=args.quiet, file=sys.stderr,
              leave=False, delay=0.5) as bar:
        def progress(done: int, total: int) -> None:
            bar.update(done - bar.n)

        motion = generate(model, conv, settings, progress=progress)
    return conv, motion


def _print_summary(conv, motion) -> None:
    """The summary line on stdout, and the conversation's note (if any) on stderr."""
    print(_summary(conv, motion))
    if conv.note:
        print(f"note: {conv.note}", file=sys.stderr)


def _summary(conv, motion) -> str:
    talk = ", ".join(f"{n} speaks {100 * motion.speaking[p].mean():.0f}%"
                     for p, n in enumerate(motion.names))
    return (f"{conv.source} ({conv.kind}): {motion.n_frames} frames at {motion.fps:g} fps "
            f"({motion.duration:.2f} s), two people; {talk}")


def _check_out(path: str | None, what: str = "motion") -> Path | None:

    return output_path(path, (".npz",), what)


# --- commands ------------------------------------------------------------------------------

def cmd_generate(args) -> int:
    out = _check_out(args.output)
    conv, motion = _generate(args)
    motion.save(out)
    _print_summary(conv, motion)
    print(f"wrote {out}")
    return 0


def cmd_run(args) -> int:
    from retarget import retarget_motion

    motion_out = _check_out(args.output)
    traj_out = _check_out(args.trajectory, "trajectory")
    video = output_path(args.video, (".mp4",), "video")
    report_path = output_path(args.report, (".json",), "report")
    size = size_arg(args.size)
    robots = robots_arg(args.robots)
    if len(robots) != 2:
        raise InputError("--robots needs two robots, one per person")
    rate = rate_arg(args.rate)
    if args.port:  # a wrong port or an absent daemon is bad input: say so before generating
        from dyadbot.cli.hardware import parse_ports, require_port

        for where in parse_ports(args.port, tuple(r.name for r in robots)).values():
            require_port(where)
    conv, motion = _generate(args)
    _print_summary(conv, motion)
    if motion_out:
        motion.save(motion_out)
        print(f"wrote {motion_out}")
    traj, summaries = retarget_motion(motion, robots, rate=rate)
    for s in summaries:
        print(s.format())
    if traj_out:
        traj.save(traj_out)
        print(f"wrote {traj_out}")
    report = run_check(traj, False, report_path, robots)
    render_outputs(traj, video, None, motion, size=size, progress=not args.quiet,
                   audio=args.conversation[0] if len(args.conversation) == 1 else None, robots=robots,
                   view=args.view)
    return finish_on_hardware(traj, report, args, robots)


def cmd_demo(args) -> int:
    """The README's first command: the bundled conversation → generated motion → robots."""
    import time

    from retarget import retarget_motion

    t0 = time.perf_counter()
    out = output_dir(args.output, "demo folder")
    size = size_arg(args.size)
    robots = robots_arg(args.robots)
    if len(robots) != 2:
        raise InputError("--robots needs two robots, one per person")
    audio = None
    if args.scripted:
        from dyadbot.demo_motion import scripted_exchange

        motion = scripted_exchange(duration=args.duration)
        print(f"scripted exchange: {motion.duration:.1f} s, two people")
    else:
        args.conversation = [str(EXAMPLE / "conversation.wav")]
        args.words_a, args.words_b = (str(EXAMPLE / f"conversation_{w}.json") for w in "ab")
        args.model, args.turns, args.style_from = None, None, None
        args.temperature, args.top_k = 1.0, 0
        conv, motion = _generate(args)
        _print_summary(conv, motion)
        print(_turn_summary(motion))
        audio = EXAMPLE / "conversation.wav"
    out.mkdir(parents=True, exist_ok=True)
    motion.save(out / "demo_motion.npz")
    traj, _ = retarget_motion(motion, robots)
    traj.save(out / "demo_trajectory.npz")
    report = run_check(traj, False, out / "demo_check.json", robots)
    render_outputs(traj, out / "demo.mp4", out / "demo_joints.png", motion, size=size,
                   progress=not args.quiet, audio=audio, robots=robots, view=args.view)
    verdict = "PASS" if report.passed else "FAIL"
    print(f"demo written to {out}/ in {time.perf_counter() - t0:.1f} s: demo.mp4 (people left, "
          f"robots right{', with the conversation as sound' if audio else ''}), demo_joints.png, "
          f"demo_motion.npz, demo_trajectory.npz, demo_check.json; check {verdict}")
    return 0 if report.passed else 1


def _turn_summary(motion) -> str:
    """When the floor changed hands: frames where the one person speaking is not the last one."""
    flags = np.asarray(motion.speaking)
    swaps, holder = [], None
    for k in np.flatnonzero(flags[0] != flags[1]):
        who = 0 if flags[0, k] else 1
        if holder is not None and who != holder:
            swaps.append(k / motion.fps)
        holder = who
    if not swaps:
        return "turns: no change of speaker"
    return f"turns: {len(swaps)} changes of speaker, at " + ", ".join(f"{t:.1f}" for t in swaps) + " s"


def cmd_variance(args) -> int:
    import os

    from dyadbot.generator import GenerationSettings, SamplingSettings, load_model
    from dyadbot.generator.calibrate import calibrate
    from dyadbot.generator.variance import describe
    from dyadbot.modelformat.manifest import MANIFEST_FILE

    root = Path(args.model)
    if not (args.remove or args.data):
        raise InputError("give --data CORPUS (clips the model was not trained on) or --remove")
    if args.cap < 1:
        raise InputError(f"--cap must be >= 1, got {args.cap:g}")
    if args.clips is not None and args.clips < 1:
        raise InputError(f"--clips must be >= 1, got {args.clips}")
    model = load_model(root)  # refuses a folder that is not a usable model
    if not os.access(root / MANIFEST_FILE, os.W_OK) or not os.access(root, os.W_OK):
        raise InputError(f"{root / MANIFEST_FILE}: not writable; copy the model folder first")
    manifest = model.manifest
    if args.remove:
        manifest.variance = None
        manifest.save(root)
        print(f"removed the variance gains from {root / MANIFEST_FILE}")
        return 0

    def progress(name: str) -> None:
        if not args.quiet:
            print(f"generated {name}", file=sys.stderr)

    settings = GenerationSettings(SamplingSettings(1.0, 0, int(args.seed)))
    manifest.variance = calibrate(model, args.data, args.cap, args.clips, settings, progress)
    manifest.save(root)
    for line in describe(manifest.variance):
        print(line)
    print(f"wrote the variance gains of {manifest.variance['source']} into {root / MANIFEST_FILE}")
    return 0


# --- registration --------------------------------------------------------------------------

def _generation_args(p) -> None:
    p.add_argument("conversation", nargs="+", metavar="CONVERSATION",
                   help="stereo wav (one person per channel), a mono wav, or two mono wavs A B")
    p.add_argument("--model", help="model folder (default: dyadbot/models/default/)")
    p.add_argument("--turns", help="speaker turns for a mono file: .rttm or .csv (start,end,speaker)")
    p.add_argument("--words-a", help="word timings of person A (.TextGrid, .json, .tsv)")
    p.add_argument("--words-b", help="word timings of person B")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    p.add_argument("--temperature", type=float, default=1.0,
                   help="sampling temperature; 0 = greedy (default 1)")
    p.add_argument("--top-k", type=int, default=0, help="sample from the k likeliest codes (0 = all)")
    p.add_argument("--listener-scale", type=float, default=None, metavar="S",
                   help="draw the listener's streams at --temperature × S (0–2; default: the "
                        "generator's, docs/generator.md \"Sampling\")")
    p.add_argument("--style-from", metavar="WAV",
                   help="take the motion style (emotion) from another recording")
    p.add_argument("--style-guidance", type=float, metavar="G",
                   help="how far to push the motion towards --style-from's style: 0 = not at "
                        "all, 1 = that style alone, more = further (default 3, at most 10)")
    p.add_argument("--style-strength", type=float, metavar="A",
                   help="how far to move the style input itself: own + A·(style − own); 0 = no "
                        "edit, 1 = the style as given (default 6, at most 10)")
    p.add_argument("--stereo-as-two", action="store_true",
                   help="read a stereo file as A = left, B = right even when both channels carry "
                        "the same voice")
    p.add_argument("--no-variance", action="store_true",
                   help="the decoders' own output, without the model's calibrated variance gains "
                        "(see `dyadbot variance`)")
    p.add_argument("--keep-voice", action="store_true",
                   help="let the model hear each voice as recorded, without moving its spectral "
                        "envelope onto the training voices' (docs/generator.md)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def register(sub) -> None:
    p = command(sub, "generate", "Generate both people's SMPL-X motion from conversation audio.",
                "dyadbot generate talk.wav -o talk_motion.npz --seed 1", cmd_generate)
    _generation_args(p)
    p.add_argument("-o", "--output", required=True, help="motion file to write (.npz, DyadMotion)")

    p = command(sub, "run", "Conversation audio → generate → retarget → MuJoCo check → video "
                "(→ hardware with --port).", "dyadbot run talk.wav --video talk.mp4", cmd_run)
    _generation_args(p)
    p.add_argument("-o", "--output", help="also save the generated motion (.npz)")
    p.add_argument("--trajectory", help="also save the robot trajectory (.npz)")
    p.add_argument("--video", help="render an MP4 of the robots with the generated people")
    p.add_argument("--size", default="640x360", help="video size WxH (default 640x360)")
    video_view_arg(p)
    p.add_argument("--report", help="write the check report as JSON")
    p.add_argument("--robots", default="desk-dxl,desk-sts",
                   help="robot for person A,robot for person B: names or paths to a robot.toml "
                        "or its folder (default desk-dxl,desk-sts)")
    p.add_argument("--rate", default="100", help="control rate of the trajectory in Hz (default 100)")
    p.add_argument("--port", action="append", metavar="ROBOT=WHERE",
                   help="stream to hardware after a passing check: " + PORT_HELP)
    p.add_argument("--force", action="store_true", help="drive hardware even when the check fails")

    p = command(sub, "variance", "Measure a model's variance gains on clips with known motion and "
                "store them in its manifest (docs/generator.md, \"Variance restoration\").",
                "dyadbot variance my_model --data calib_corpus", cmd_variance)
    p.add_argument("model", metavar="MODEL", help="model folder made by `dyadbot export`")
    p.add_argument("--data", help="two-person corpus the model was not trained on "
                                  "(e.g. `dyadbot corpus synth --seed 2000 --hours 0.1`)")
    p.add_argument("--clips", type=int, help="use at most this many clips (default all)")
    p.add_argument("--cap", type=float, default=4.0,
                   help="largest gain of any feature column (default 4; gains are >= 1)")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    p.add_argument("--remove", action="store_true", help="remove the model's variance gains")
    p.add_argument("--quiet", action="store_true", help="no per-clip lines")

    p = command(sub, "demo", "Run the bundled example conversation: generated motion on both robots, "
                "to video.", "dyadbot demo -o demo_out", cmd_demo)
    p.add_argument("-o", "--output", default="demo_out", help="folder for the results (default demo_out)")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    p.add_argument("--size", default="640x360", help="video size WxH (default 640x360)")
    video_view_arg(p)
    p.add_argument("--robots", default="desk-dxl,desk-sts",
                   help="robot of person A,robot of person B: names or paths to a robot.toml or "
                        "its folder (default desk-dxl,desk-sts)")
    p.add_argument("--scripted", action="store_true",
                   help="replay a scripted exchange made in code instead (no model, no audio)")
    p.add_argument("--duration", type=float, default=8.0,
                   help="seconds of the scripted exchange (default 8)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
