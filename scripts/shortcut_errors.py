#!/usr/bin/env python
"""The error of each speed shortcut on a scene (``dem_drum.shortcuts``): the wall-gap
distribution, the detachment and flight height d_max of beads leaving the wall, for variants of
the time-step safety, the contact stiffness and Brenner's table, against the tightest variant.

    python scripts/shortcut_errors.py configs/ring_section.yaml --transient 0.25 --duration 0.45 \\
        --out docs/results/shortcuts/ring_section.json

Each variant is a list of ``key=value`` overrides (``--variant "time.safety=0.1"``, repeatable;
the defaults below); the first variant is the reference.  The JSON is rewritten after every
variant (a stopped study keeps what it measured; ``--resume`` skips the variants already in it);
a markdown table of the errors goes to stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from datetime import date

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: reference first: the smallest step; then the default, the safety and stiffness shortcuts, the
#: closed-form Brenner factor (its difference from the default is the table's error, below the
#: noise), and a stiffer contact as the reference of the stiffness
DEFAULT_VARIANTS = [
    "time.safety=0.0125",
    "time.safety=0.025",
    "",
    "time.safety=0.1",
    "forces.brenner_table=false",
    "contact.stiffness=12.0",
    "contact.stiffness=1.5",
    "contact.stiffness=0.75",
]


def _commit() -> str:
    try:
        return subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("--variant", action="append", default=None, help="overrides 'k=v k2=v2' (repeatable; first = reference)")
    ap.add_argument("--transient", type=float, default=0.25)
    ap.add_argument("--duration", type=float, default=0.45)
    ap.add_argument("--cadence", type=float, default=5e-4)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="overrides for every variant")
    ap.add_argument("--out", required=True, help="JSON file (rewritten after each variant)")
    ap.add_argument("--resume", action="store_true", help="keep the variants already in --out")
    args = ap.parse_args(argv)

    from dem_drum.config import load_config, parse_overrides
    from dem_drum.errors import DemDrumError
    from dem_drum.shortcuts import COMPARED, relative_errors, wall_statistics

    variants = args.variant if args.variant else DEFAULT_VARIANTS
    try:
        common = parse_overrides(args.set)
        specs = {spec: parse_overrides(spec.split()) for spec in variants}
    except DemDrumError as e:
        print(f"shortcut_errors: {e}", file=sys.stderr)
        return 2
    doc = {"config": os.path.relpath(os.path.abspath(args.config), ROOT), "common_overrides": common,
           "transient_s": args.transient, "duration_s": args.duration, "cadence_s": args.cadence,
           "commit": _commit(), "date": date.today().isoformat(),
           "machine": f"{platform.machine()}, {os.cpu_count()} cores",
           "numba_threads": os.environ.get("NUMBA_NUM_THREADS", "default"), "rows": []}
    if args.resume and os.path.exists(args.out):
        with open(args.out) as f:
            doc["rows"] = json.load(f)["rows"]
    have = {r["variant"] for r in doc["rows"]}
    for spec in variants:
        if spec in have:
            continue
        try:
            cfg = load_config(args.config, {**common, **specs[spec]})
        except DemDrumError as e:
            print(f"shortcut_errors: {e}", file=sys.stderr)
            return 2
        print(f"[{spec or 'default'}] ...", file=sys.stderr, flush=True)
        row = wall_statistics(cfg, transient=args.transient, duration=args.duration, cadence=args.cadence)
        row["variant"] = spec
        doc["rows"].append(row)
        tmp = args.out + ".tmp"
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(tmp, "w") as f:
            json.dump(doc, f, indent=1)
        os.replace(tmp, args.out)
        print(f"[{spec or 'default'}] dt {row['dt_s']:.3e} s, {row['cpu_s']:.0f} CPU s", file=sys.stderr, flush=True)
    rows = sorted(doc["rows"], key=lambda r: variants.index(r["variant"]) if r["variant"] in variants else 99)
    ref = rows[0]
    errs = relative_errors(rows, ref)
    cols = [k for k in COMPARED if k != "gap_q10_m"]
    print(f"reference: {ref['variant'] or 'default'} (dt {ref['dt_s']:.3e} s)\n")
    print("| variant | dt [µs] | CPU [s] | " + " | ".join(cols) + " |")
    print("|---|---|---|" + "---|" * len(cols))
    for r, e in zip(rows, errs):
        cells = [f"{e[k]:+.2f}°" if k == "detach_angle_deg" else f"{100 * e[k]:+.2f} %" for k in cols]
        print(f"| {r['variant'] or 'default'} | {1e6 * r['dt_s']:.2f} | {r['cpu_s']:.0f} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
