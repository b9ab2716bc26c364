"""Experiment 2 of the study, headless: cued ESNs follow requested sequences, uncued do not.

    python scripts/experiment2.py --runs 10 --workers 2

The same as `robotmaze experiment2 ...` (same flags; `--help` lists them).
"""

import sys

from robotmaze import cli

if __name__ == "__main__":
    sys.exit(cli.main(["experiment2", *sys.argv[1:]]))
