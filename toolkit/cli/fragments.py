"""``embryo fragments select``: informative fragments of a stimulus set's training images."""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fragments", help="informative fragments (Ullman et al. 2002) of a stimulus set",
        description="Fragments of the training images of a stimulus set.")
    p.epilog = examples(
        "embryo fragments select stimuli/sets/pilot --out fragments/")
    inner = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    s = inner.add_parser(
        "select", help="choose the k most informative fragments, and matched controls",
        description="Cut candidate fragments from STIMULI's training images (inside the "
                    "object masks, at several sizes), give each the threshold that maximises "
                    "the mutual information between its feature and the category, and choose "
                    "k greedily, each adding the most information given those already "
                    "chosen. Writes OUT/selection.json with one PNG per fragment, "
                    "OUT/fragments.png (like the paper's Figure 8), and matched uninformative "
                    "controls in OUT/controls/.")
    s.epilog = examples(
        "embryo fragments select stimuli/sets/pilot --out fragments/",
        "embryo fragments select stimuli/sets/pilot --k 4 --sizes 48,64 --no-controls --out "
        "fragments-4/")
    s.add_argument("stimuli", type=Path, metavar="STIMULI", help="stimulus set folder")
    s.add_argument("--out", type=Path, required=True,
                   help="output folder (or its selection.json)")
    s.add_argument("--k", type=int, default=8, help="informative fragments (default 8)")
    s.add_argument("--sizes", default="48,64,96", help="fragment sides, pixels (48,64,96)")
    s.add_argument("--candidates", type=int, default=400, help="candidates sampled (400)")
    s.add_argument("--inside", type=float, default=0.5,
                   help="fraction of a fragment that must lie on the object (0.5)")
    s.add_argument("--min-std", type=float, default=0.08,
                   help="least standard deviation of a candidate's luminance (0-1): smooth "
                        "shading alone matches almost anywhere (0.08)")
    s.add_argument("--window", type=int, help="search only this many pixels around each "
                                              "fragment's origin (default: whole image)")
    s.add_argument("--seed", type=int, default=0, help="seed of the candidate sampling")
    s.add_argument("--no-controls", action="store_true", help="skip uninformative controls")
    s.add_argument("--control-mi", type=float,
                   help="most information a control may carry, bits (default: what a "
                        "fragment carries by chance on these images, the median MI once the "
                        "categories are shuffled)")
    s.add_argument("--images", choices=("auto", "shown", "clean"), default="auto",
                   help="cut and measure fragments on the images shown, or on a camouflaged "
                        "set's clean renders of the same views (an observer who has found "
                        "the object); auto (default): clean where the set has them")
    s.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.errors import InputError
    from toolkit.inference.study import FragmentSettings, save_fragments, select_fragments
    from toolkit.stimset.manifest import load_set, require_intact

    try:
        sizes = tuple(int(v) for v in args.sizes.split(","))
    except ValueError:
        raise InputError(f"--sizes {args.sizes!r}; expected comma-separated whole numbers "
                         "such as 48,64,96") from None
    if not 0.0 <= args.min_std < 1.0:
        raise InputError(f"--min-std {args.min_std}; expected a luminance standard deviation "
                         "in [0, 1)")
    if args.k < 1 or args.candidates < args.k:
        raise InputError(f"--k {args.k} with --candidates {args.candidates}; expected "
                         "1 <= k <= candidates")
    if args.out.suffix == ".json" and args.out.name != "selection.json":
        raise InputError(f"--out {args.out}; expected a folder, or a path ending in "
                         "selection.json (the selection is written as FOLDER/selection.json "
                         "beside its fragment PNGs)")
    out = args.out.parent if args.out.suffix == ".json" else args.out
    stimset = load_set(args.stimuli)
    require_intact(stimset)
    settings = FragmentSettings(k=args.k, sizes=sizes, candidates=args.candidates,
                                inside=args.inside, min_std=args.min_std,
                                controls=not args.no_controls,
                                control_mi=args.control_mi,
                                window=args.window,
                                seed=args.seed, images=args.images)
    from toolkit.io import folder_out, staged

    folder_out(out)
    informative, controls = select_fragments(stimset, settings)
    with staged(out, inputs=[stimset.path(f) for f in stimset.files]) as stage:
        path = out / save_fragments(stage, stimset, informative, controls).relative_to(stage)
    bits = ", ".join(f"{mi:.3f}" for mi in informative.mi)
    on = " on the clean renders" if informative.meta["images"] == "clean" else ""
    say(f"{path}: {len(informative)} fragments{on} (MI {bits} bits)"
        + (f"; {len(controls)} controls in {out / 'controls'}" if controls else ""))
    return 0
