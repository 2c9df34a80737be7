"""``embryo report``: a stimulus set's own page, written again (``embryo build`` writes one)."""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report", help="write a stimulus set's report page (sheets, sizes, features, tree)",
        description="Write the HTML page of the stimulus set in SET into OUT: the contact "
                    "sheet of each category, the image sizes and mesh features each category "
                    "reached against its targets, the exemplars' shape-distance matrix and "
                    "dendrogram, every image's measures and every exemplar's features as "
                    "CSV, and the fragment ideal observer's expected accuracy on the test "
                    "images. `embryo build` writes the same page into SET/report/.")
    p.epilog = examples(
        "embryo report stimuli/sets/pilot --out pilot-report/")
    p.add_argument("folder", type=Path, metavar="SET")
    p.add_argument("--out", type=Path, required=True, metavar="REPORT_DIR")
    p.add_argument("--no-observer", action="store_true",
                   help="leave out the fragment ideal observer's expected accuracy (which "
                        "selects fragments from the training images: a minute for a "
                        "hundred 512-pixel images)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.errors import InputError
    from toolkit.io import folder_out, read_mesh, staged
    from toolkit.stimset.manifest import load_set, require_intact
    from toolkit.stimset.report import REPORT, write_set_report

    stimset = load_set(args.folder)
    require_intact(stimset)
    if args.out.resolve() == (stimset.root / REPORT).resolve():
        raise InputError(f"--out {args.out}: the set's own report is one of its hashed files; "
                         "expected another folder")
    if not all(s.measures for s in stimset.stimuli):
        raise InputError(f"{args.folder}: the manifest records no image measures (built by an "
                         "older toolkit); expected a set built by this one (build it again)")
    folder_out(args.out)
    meshes = {e.id: read_mesh(stimset.path(e.mesh)) for e in stimset.exemplars}
    observer = None
    if not args.no_observer:
        from toolkit.inference.study import expected_accuracy

        observer = expected_accuracy(stimset)
    with staged(args.out) as stage:
        write_set_report(stage, stimset.root, stimset.name, stimset.recipe,
                         stimset.categories, stimset.exemplars, stimset.stimuli, meshes,
                         observer)
    if observer is not None:
        say(f"ideal observer: {observer['accuracy']:.3f} of {observer['test_images']} novel "
            f"test images (exact p(F|C): {observer['accuracy_exact']:.3f}; chance "
            f"{observer['chance']:.3f})")
    say(f"report: {args.out / 'index.html'}")
    return 0
