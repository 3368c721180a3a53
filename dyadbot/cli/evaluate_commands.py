"""Sub-command `dyadbot evaluate`: the paper's metrics for speaker and listener on held-out clips.

onnxruntime and numpy only (never torch): the models run through `dyadbot.generator`, the
FGD extractor through `dyadbot.evaluation.extractor`. See docs/evaluation.md.
"""

from __future__ import annotations

import json
import shlex
from pathlib import Path

from dyadbot.cli.common import command, output_path
from dyadbot.errors import InputError


def _command_line(args) -> str:
    """The command that reproduces these tables (options left at their defaults omitted)."""
    parts = ["dyadbot", "evaluate"]
    for m in args.model or []:
        parts += ["--model", m]
    parts += ["--data", args.data]
    for flag, value, default in (
            ("--train-data", args.train_data, None), ("--seeds", args.seeds, 1),
            ("--seed", args.seed, 0), ("--temperature", args.temperature, 1.0),
            ("--top-k", args.top_k, 0), ("--listener-scale", args.listener_scale, None),
            ("--fgd", args.fgd, None),
            ("--edit-clips", args.edit_clips, 6), ("--style-guidance", args.style_guidance, None),
            ("--style-strength", args.style_strength, None), ("--max-clips", args.max_clips, None),
            ("--cache", args.cache, None), ("-o", args.output, None), ("--json", args.json, None)):
        if value != default:
            parts += [flag, f"{value:g}" if isinstance(value, float) else str(value)]
    parts += [flag for flag, on in (("--no-words", args.no_words),
                                    ("--baselines-only", args.baselines_only)) if on]
    return " ".join(shlex.quote(str(p)) for p in parts)


def cmd_evaluate(args) -> int:
    from dyadbot.atomic import atomic_output
    from dyadbot.evaluation.runner import EvalSettings, evaluate
    from dyadbot.evaluation.table import markdown

    out_md = output_path(args.output, (".md",), "table")
    out_json = output_path(args.json, (".json",), "results")
    if not args.model and not args.baselines_only:
        raise InputError("give at least one --model DIR (or --baselines-only for the reference "
                         "and baseline rows alone)")
    settings = EvalSettings(
        models=[Path(m) for m in args.model or []], data=Path(args.data),
        train_data=Path(args.train_data) if args.train_data else None, seeds=args.seeds,
        seed=args.seed, temperature=args.temperature, top_k=args.top_k,
        listener_scale=args.listener_scale,
        fgd=Path(args.fgd) if args.fgd else None, edit_clips=args.edit_clips,
        style_guidance=args.style_guidance, style_strength=args.style_strength,
        words=not args.no_words, cache=Path(args.cache) if args.cache else None,
        max_clips=args.max_clips, progress=not args.quiet)
    result = evaluate(settings)
    text = markdown(result, _command_line(args) if args.record_command else None)
    print(text)
    if out_md:
        with atomic_output(out_md) as tmp:
            tmp.write_text(text, encoding="utf-8")
        print(f"wrote {out_md}")
    if out_json:
        with atomic_output(out_json) as tmp:
            tmp.write_text(json.dumps(result.to_json(), indent=1) + "\n", encoding="utf-8")
        print(f"wrote {out_json}")
    return 0


def register(sub) -> None:
    p = command(sub, "evaluate", "Score generator models on held-out clips with the paper's "
                "metrics (FGD, BC, Variation, face L2/LVD, CCC, TLCC) and the corpus rules.",
                "dyadbot evaluate --model runs/model --data heldout --train-data corpus -o eval.md",
                cmd_evaluate)
    p.add_argument("--model", action="append", metavar="DIR",
                   help="model folder made by `dyadbot export` (repeatable: one row each)")
    p.add_argument("--data", required=True,
                   help="held-out corpus folder (`dyadbot corpus synth` with another seed)")
    p.add_argument("--train-data", metavar="DIR",
                   help="training corpus folder, for the mean-pose and random-clip rows")
    p.add_argument("--seeds", type=int, default=1,
                   help="sampling seeds per model (≥ 2 gives Var seeds; default 1)")
    p.add_argument("--seed", type=int, default=0, help="first sampling seed (default 0)")
    p.add_argument("--temperature", type=float, default=1.0, help="sampling temperature (default 1)")
    p.add_argument("--top-k", type=int, default=0, help="sample from the k likeliest codes (0 = all)")
    p.add_argument("--listener-scale", type=float, metavar="S",
                   help="draw the listener's streams at --temperature × S, as `generate "
                        "--listener-scale` (default: generate's)")
    p.add_argument("--fgd", metavar="DIR",
                   help="FGD extractor folder (default: the shipped dyadbot/models/fgd/)")
    p.add_argument("--edit-clips", type=int, default=6,
                   help="clips generated again with a happy and a sad style (0 = no emotion "
                        "editing check; default 6)")
    p.add_argument("--style-guidance", type=float, metavar="G",
                   help="how far the emotion edit pushes towards the other style, as in "
                        "`generate --style-guidance` (default: generate's, 3)")
    p.add_argument("--style-strength", type=float, metavar="A",
                   help="how far the emotion edit moves the style input, as in "
                        "`generate --style-strength` (default: generate's, 6)")
    p.add_argument("--no-words", action="store_true", help="generate without the words.json text")
    p.add_argument("--max-clips", type=int, help="use only the first N held-out clips")
    p.add_argument("--cache", metavar="DIR",
                   help="keep generated motion here and reuse it on the next run")
    p.add_argument("--baselines-only", action="store_true",
                   help="no model: only the ground-truth and baseline rows")
    p.add_argument("-o", "--output", help="write the markdown tables here (.md)")
    p.add_argument("--json", help="write every figure here (.json)")
    p.add_argument("--record-command", action="store_true",
                   help="put the command line above the tables")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
