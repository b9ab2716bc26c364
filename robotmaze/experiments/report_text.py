"""Numbers as the reports and the commands print them: the open-loop fit line, a table
cell, and how long the closed loops ran (in steps, or judged in loops)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def open_loop_fit(open_loop: Mapping[str, Any]) -> str:
    """'NRMSE m (var v), R2 m (var v)': the open-loop line of a results JSON's `open_loop`
    (means and variances over runs), as the commands print it and the study quotes it."""
    nrmse, r2 = open_loop["nrmse"], open_loop["r2"]
    return (
        f"NRMSE {nrmse['mean']:.4f} (var {nrmse['var']:.1e}), "
        f"R2 {r2['mean']:.4f} (var {r2['var']:.1e})"
    )


def format_value(value: float | None, digits: int = 3) -> str:
    """A number for a table (`digits` decimals), or '-' when there is none (for an accuracy:
    no decision was taken)."""
    return "-" if value is None else f"{value:.{digits}f}"


def alternation_verdict(closed_loop: Mapping[str, Any]) -> str:
    """What an alternating run of experiment 1 did (its results' `closed_loop`): "alternate
    for N steps", or, judged in loops (`loops` set), "complete K alternating loops ..."."""
    if closed_loop.get("loops") is None:
        return f"alternate for {closed_loop['steps']} steps"
    return (
        f"complete {closed_loop['loops']} alternating loops (within {closed_loop['steps']} "
        "steps, the budget at the pace of the tutor data)"
    )


def run_length(results: Mapping[str, Any]) -> str:
    """How long experiment 2's closed loops ran (its results' `steps` and `loops`)."""
    if results.get("loops") is None:
        return f"{results['steps']} steps per run"
    return (
        f"judged in their first {results['loops']} decisions (the cued ESN's runs: "
        f"{results['steps']} steps, the budget at the pace of its tutor data)"
    )
