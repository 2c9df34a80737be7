"""``embryo serve``: the study server for a site of ``embryo web``, on a lab's own machine."""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve", help="serve a site of embryo web and save its sessions' data",
        description="Serve SITE over HTTP until interrupted. A participant's page (URL "
                    "?participant=ID, or PROLIFIC_PID) claims the next counterbalanced slot "
                    "of the site's stimulus set under the same lock as embryo run; every "
                    "finished trial is appended to DATA/<stem>.csv and fsync-ed before the "
                    "page goes on, so a closed tab or a killed server loses nothing "
                    "finished, and the same URL resumes the session. `embryo analyze --data "
                    "DATA` reads the folder as it is.")
    p.epilog = examples(
        "embryo serve site/ --data experiments/category_learning/data",
        "embryo serve site/ --data data/ --host 0.0.0.0 --port 8080")
    p.add_argument("site", type=Path, metavar="SITE", help="a site written by embryo web")
    p.add_argument("--data", type=Path, required=True, metavar="DIR",
                   help="data folder (made if missing)")
    p.add_argument("--stimuli", type=Path, metavar="DIR",
                   help="the site's stimulus set on this machine (default: the folder the "
                        "site was built from)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000; 0: any free)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.errors import InputError
    from toolkit.online.server import serve

    if not 0 <= args.port <= 65535:
        raise InputError(f"--port {args.port}; expected 0..65535")
    try:
        serve(args.site, args.data, args.host, args.port, stimuli=args.stimuli,
              ready=lambda url: say(f"serving {args.site} at {url}?participant=ID "
                                    f"(data in {args.data}); Ctrl-C stops"))
    except OSError as exc:
        raise InputError(f"cannot listen on {args.host}:{args.port} ({exc.strerror or exc})"
                         ) from None
    return 0
