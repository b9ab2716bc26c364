"""What the ESN's readout learns to output, and how a heading is read back from it.

Two encodings of the tutor's heading command:

- "heading": the unwrapped heading itself, one output (the paper's target). Its level
  carries the last loop: in the stem it is about 0 after one loop and about -2 pi after
  the other, which is part of how the uncued ESN remembers. But it winds: every loop
  adds or removes 2 pi, so a sequence with repeats (RR, LLL ...) drives it to levels
  (-4 pi, -6 pi ...) whose absolute value no network can know from its inputs.
- "heading_vector": (cos, sin) of the heading, two outputs, read back with atan2. It has
  no winding, so any sequence of loops gives the same targets along the same path: what
  the cued ESN needs, since its training sequence mixes repeats and alternations. The
  drive steers toward the heading modulo 2 pi (`drive.wheel_speeds` wraps the error), so
  nothing is lost for control.
"""

from __future__ import annotations

import numpy as np

TARGETS = ("heading", "heading_vector")
_OUTPUTS = {"heading": 1, "heading_vector": 2}


def n_outputs(kind: str) -> int:
    """How many readout outputs the encoding `kind` has."""
    return _OUTPUTS[kind]


def encode(kind: str, heading: np.ndarray) -> np.ndarray:
    """(T,) headings [rad] -> (T, n_outputs(kind)) readout targets."""
    heading = np.asarray(heading, dtype=np.float64)
    if kind == "heading":
        return heading[:, None]
    return np.stack([np.cos(heading), np.sin(heading)], axis=1)


def decode(kind: str, outputs: np.ndarray) -> np.ndarray:
    """(..., n_outputs(kind)) readout outputs -> (...) headings [rad].

    "heading" gives the output unchanged; "heading_vector" gives atan2(sin, cos), in
    [-pi, pi] (the direction of the output vector, whatever its length).
    """
    outputs = np.asarray(outputs, dtype=np.float64)
    if kind == "heading":
        return outputs[..., 0]
    return np.arctan2(outputs[..., 1], outputs[..., 0])
