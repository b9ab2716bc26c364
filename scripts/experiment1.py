"""Experiment 1 of the study, headless: tutor data, many ESNs, open- and closed-loop results.

    python scripts/experiment1.py --runs 50 --steps 50000 --closed-loop-steps 7000 --workers 2

The same as `robotmaze experiment1 ...` (same flags; `--help` lists them).
"""

import sys

from robotmaze import cli

if __name__ == "__main__":
    sys.exit(cli.main(["experiment1", *sys.argv[1:]]))
