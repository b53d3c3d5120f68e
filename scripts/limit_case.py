#!/usr/bin/env python
"""N = 1 limit case: one bead in the DEM, released at the detachment point, against the seed's
single-particle model.  The code is :mod:`dem_drum.limit_case`; this is its command line.

    python scripts/limit_case.py [--f 3.5] [--json] [--config CONFIG] [--set k=v ...] [--safety S]
"""

import sys

from dem_drum.limit_case import main

if __name__ == "__main__":
    sys.exit(main())
