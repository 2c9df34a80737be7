"""``embryo web``: the category-learning session as a static site for the browser (jsPsych)."""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "web", help="write the session as a static site that runs in a browser (jsPsych)",
        description="Write SITE: the session of `embryo run` over the stimulus set STIMULI, "
                    "with the same config, as a jsPsych page. Serve it with `embryo serve "
                    "SITE --data DIR` (slots claimed under the set's lock, each trial saved "
                    "on the server), put it in JATOS, or open it standalone with "
                    "?participant=ID&slot=N&standalone (the data are offered for download at "
                    "the end). The participant id comes from the URL: PROLIFIC_PID or "
                    "--id-param.")
    p.epilog = examples(
        "embryo web stimuli/sets/pilot --out site/",
        "embryo web stimuli/sets/pilot --out site/ --config experiments/category_learning/"
        "config.toml --completion-url https://app.prolific.com/submissions/complete?cc=XXXX")
    p.add_argument("stimuli", type=Path, metavar="STIMULI", help="stimulus set folder")
    p.add_argument("--out", type=Path, required=True, metavar="SITE",
                   help="the site's folder (new or empty)")
    p.add_argument("--config", type=Path, metavar="PATH",
                   help="session settings (the config.toml of embryo run); default: the "
                        "built-in defaults")
    p.add_argument("--seed", type=int, default=1,
                   help="seed of the slots' schedules for a site run without embryo serve "
                        "(default 1)")
    p.add_argument("--slots", type=int, metavar="N",
                   help="slots written for a site run without embryo serve (default: one "
                        "counterbalancing cycle)")
    p.add_argument("--id-param", default="participant", metavar="NAME",
                   help="URL parameter with the participant id, beside PROLIFIC_PID "
                        "(default participant)")
    p.add_argument("--completion-url", default="", metavar="URL",
                   help="where the end screen sends the participant (Prolific's completion "
                        "link)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.online.site import build_site, load_site

    out = build_site(args.stimuli, args.out, config=args.config, seed=args.seed,
                     slots=args.slots, id_param=args.id_param,
                     completion_url=args.completion_url)
    record = load_site(out)
    say(f"{out}: a site of {len(record['files'])} images and {record['slots']} slots; serve "
        f"it with: embryo serve {out} --data DIR")
    return 0
