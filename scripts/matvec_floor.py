"""The reservoir's W @ x product four ways, on this machine: is a dense or float32 W faster?

    python scripts/matvec_floor.py [--preset uncued_physics] [--repeats 5000] [--threads 1]

W is the preset's own (drawn from seed 0, rescaled to its spectral radius), as CSR float64
(what `reservoir.update` runs), CSR float32, dense float64 and dense float32 (BLAS gemv),
each on one state vector, with the BLAS thread count fixed (the experiment jobs run one
thread each). Prints microseconds per product, the fastest of three passes.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from robotmaze.reservoir.config import load_config
from robotmaze.reservoir.network import Esn

PASSES = 3


def per_product_us(matrix, x: np.ndarray, repeats: int) -> float:
    """The fastest of `PASSES` passes of `repeats` products, in microseconds per product."""
    best = float("inf")
    for _ in range(PASSES):
        began = time.perf_counter()
        for _ in range(repeats):
            matrix @ x
        best = min(best, (time.perf_counter() - began) / repeats)
    return best * 1e6


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="uncued_physics")
    parser.add_argument("--repeats", type=int, default=5000)
    parser.add_argument("--threads", type=int, default=1, help="BLAS threads")
    args = parser.parse_args(argv)
    w = Esn(load_config(args.preset), 0).W.tocsr()
    x = np.random.default_rng(0).uniform(-1, 1, w.shape[0])
    print(f"W: {w.shape[0]} units, {w.nnz} weights; {args.threads} BLAS thread(s)")
    with threadpool_limits(args.threads):
        for dtype in (np.float64, np.float32):
            sparse_w = w.astype(dtype)
            for name, matrix in (("CSR", sparse_w), ("dense", sparse_w.toarray())):
                us = per_product_us(matrix, x.astype(dtype), args.repeats)
                print(f"{name:5s} {np.dtype(dtype).name}: {us:7.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
