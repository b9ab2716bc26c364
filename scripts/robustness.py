"""Robustness: does the alternation survive another body, and does retraining restore it?

    python scripts/robustness.py [--robots models/robots/*.xml] [--perturb SPEC ...]
                                 [--sweep sensor_noise=0,0.01,0.02,0.04,0.08] [--runs 2]

The same as `robotmaze robustness ...` (same flags; `--help` lists them).
"""

import sys

from robotmaze import cli

if __name__ == "__main__":
    sys.exit(cli.main(["robustness", *sys.argv[1:]]))
