"""Reference cue logs and datasets (``python -m jaxmca.reference``, also ``python -m jaxmca.data``).

    python -m jaxmca.reference generate --out data/generated   # train (84 min), test (5 min), validation (15 x 51 s)
    python -m jaxmca.reference check FILE                      # validate and summarise a log
    python -m jaxmca.reference resample FILE --out OUT.csv     # to the 12 ms grid
    python -m jaxmca.reference plot FILE --out cues.png
    python -m jaxmca.reference summary DIR                     # per-channel percentiles of a split
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from jaxmca import tools
from jaxmca.reference.cuelog import LogError, LogLimits, read_csv, resample, summarise, write_csv
from jaxmca.reference.datasets import coverage, generate
from jaxmca.reference.plots import plot_cues


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.reference", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=tools.epilog("jaxmca.reference"))
    sub = parser.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generate", help="write the train, test and validation datasets")
    g.add_argument("--out", required=True)
    g.add_argument("--seed", type=int, default=0)
    c = sub.add_parser("check", help="validate a log and print a summary")
    c.add_argument("file")
    c.add_argument("--max-gap-s", type=float, default=LogLimits.max_gap_s)
    r = sub.add_parser("resample", help="resample a log to 12 ms and write it")
    r.add_argument("file")
    r.add_argument("--out", required=True)
    p = sub.add_parser("plot", help="plot the six cue channels of a log (PNG)")
    p.add_argument("file")
    p.add_argument("--out", required=True)
    s = sub.add_parser("summary", help="coverage percentiles of a written split folder")
    s.add_argument("folder")
    args = parser.parse_args(argv)
    try:
        if args.command == "generate":
            start = time.perf_counter()
            manifest = generate(args.out, args.seed, progress=True)
            counts = {k: {"files": len(v["files"]), "duration_s": v["duration_s"]} for k, v in manifest["splits"].items()}
            print(json.dumps(counts | {"out": args.out, "wall_s": round(time.perf_counter() - start, 2)}, indent=2))
        elif args.command == "check":
            print(json.dumps(summarise(read_csv(args.file, LogLimits(max_gap_s=args.max_gap_s))), indent=2))
        elif args.command == "resample":
            write_csv(args.out, resample(read_csv(args.file)))
            print(f"wrote {args.out}")
        elif args.command == "plot":
            plot_cues(read_csv(args.file), args.out)
            print(f"wrote {args.out}")
        elif args.command == "summary":
            names = sorted(n for n in os.listdir(args.folder) if n.endswith(".csv"))
            print(json.dumps(coverage([read_csv(os.path.join(args.folder, n)) for n in names]), indent=2))
    except LogError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


