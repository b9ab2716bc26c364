"""The entry points: `import robotmaze` is light, building the command line's parsers imports
no Rerun, ESN or analysis (`robotmaze --help`), each command imports only what it needs, and
Ctrl-C while the command line is still importing ends with one line and exit 130, no
traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import robotmaze
from robotmaze.control.rollout import summarize
from robotmaze.world.task import load

CONSOLE_SCRIPT = Path(sys.executable).with_name("robotmaze")
HEAVY_MODULES = ("numpy", "mujoco", "dm_control", "reservoirpy", "rerun", "scipy")
# What no parser needs: Rerun, the ESN and the analysis's libraries.
NOT_FOR_PARSING = ("rerun", "reservoirpy", "sklearn", "matplotlib", "scipy")
SIMULATION = ("mujoco", "dm_control")


def _fresh_python(code: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    return done.stdout.strip()


def _imported(*argv: str) -> set[str]:
    """The top-level packages `python -X importtime -m robotmaze ARGV` imports."""
    done = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "robotmaze", *argv],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert done.returncode == 0, done.stderr[-2000:]
    rows = [line.split("|") for line in done.stderr.splitlines() if line.startswith("import time:")]
    names = {row[-1].strip() for row in rows if len(row) == 3}
    assert "robotmaze.cli" in names, done.stderr[-2000:]  # The output was read right.
    return {name.split(".")[0] for name in names}


@pytest.mark.parametrize(
    "argv", [["--help"], ["check-robot", "--help"], ["rollout", "--help"]], ids=" ".join
)
def test_the_help_imports_no_rerun_esn_or_analysis(argv):
    assert _imported(*argv).isdisjoint(NOT_FOR_PARSING)


def test_the_help_imports_no_simulation():
    assert _imported("--help").isdisjoint(SIMULATION)


def test_the_tool_parsers_import_nothing_heavy():
    code = (
        "import argparse, sys\n"
        "from robotmaze.cli import bodies, scene, tools\n"
        "sub = argparse.ArgumentParser().add_subparsers()\n"
        "for module in (tools, scene, bodies):\n"
        "    for add_parser in module.PARSERS:\n"
        "        add_parser(sub)\n"
        "print(sorted({{m.split('.')[0] for m in sys.modules}} & {!r}))"
    )
    assert _fresh_python(code.format(set(HEAVY_MODULES) | set(NOT_FOR_PARSING))) == "[]"


def test_check_robot_imports_the_simulation_only():
    imported = _imported("check-robot", "heavy")
    assert {"mujoco", "dm_control"} <= imported
    assert imported.isdisjoint({"rerun", "reservoirpy", "sklearn", "matplotlib"})


def test_the_parsers_defaults_are_their_modules_constants():
    from robotmaze.analysis import collect, lesions, memory
    from robotmaze.cli import defaults
    from robotmaze.control import loop_time, rollout
    from robotmaze.experiments import study
    from robotmaze.learning import dataset
    from robotmaze.reservoir import config

    assert defaults.MAX_STEPS == rollout.MAX_STEPS
    assert defaults.DATASET_STEPS == dataset.DEFAULT_STEPS
    assert defaults.DATASET_HEADING_NOISE_RAD == dataset.DEFAULT_HEADING_NOISE_RAD
    assert defaults.ANALYSIS_STEPS == collect.DEFAULT_STEPS
    assert defaults.DEFAULT_UNCUED_PRESET == config.DEFAULT_UNCUED_PRESET
    assert defaults.PAPER_UNCUED_PRESET == config.PAPER_UNCUED_PRESET
    assert defaults.TRAINING_METHODS == config.TRAINING_METHODS
    assert defaults.STUDY_REFERENCE == study.REFERENCE_REPORT
    assert defaults.LESION_DOSES == memory.DEFAULT_LESION_DOSES
    assert defaults.LESION_RUNS == memory.DEFAULT_LESION_RUNS
    assert defaults.LESION_STEPS == lesions.LESION_STEPS
    assert defaults.TRANSPLANT_RUNS == memory.DEFAULT_TRANSPLANT_RUNS
    assert defaults.LOOPS == loop_time.DEFAULT_LOOPS
    assert defaults.MAX_CLOSED_LOOP_STEPS == loop_time.MAX_CLOSED_LOOP_STEPS


def test_import_robotmaze_loads_no_heavy_module():
    code = "import sys, robotmaze; print(sorted(m for m in sys.modules if m in {!r}))"
    assert _fresh_python(code.format(set(HEAVY_MODULES))) == "[]"


def test_the_exported_names_are_listed_and_resolve():
    assert set(robotmaze.__all__) <= set(dir(robotmaze))
    assert robotmaze.__version__ and "scripting API" in robotmaze.__doc__
    for name in robotmaze.__all__:
        assert callable(getattr(robotmaze, name)), name
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        robotmaze.nothing  # noqa: B018 (the attribute access is the test)


def test_the_lazy_names_are_the_modules_objects():
    assert robotmaze.load is load and robotmaze.summarize is summarize


@pytest.mark.parametrize(
    "command",
    [[str(CONSOLE_SCRIPT), "--help"], [sys.executable, "-m", "robotmaze", "--help"]],
    ids=["console script", "python -m robotmaze"],
)
def test_ctrl_c_during_the_imports_is_one_line_and_exit_130(command):
    if not Path(command[0]).exists():
        pytest.skip("the console script is not installed beside this Python")
    process = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # Python reports each import on stderr as it ends: the interrupt is sent once
        # `robotmaze.files` is imported, which `main` does with the signals held, while
        # the parsers are still to be built.
        env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "PYTHONPROFILEIMPORTTIME": "1"},
    )
    for line in process.stderr:
        if line.rstrip().endswith("| robotmaze.files"):
            break
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    said = [line for line in stderr.splitlines() if not line.startswith("import time:")]
    assert "Traceback" not in stderr, stderr
    assert process.returncode == 130, (process.returncode, said)
    assert said == ["robotmaze: interrupted"] and "usage" not in stdout
