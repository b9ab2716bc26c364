"""Remake the README's screenshots (docs/*.png) from fresh recordings, with one command.

    python scripts/screenshots.py                 # every screenshot
    python scripts/screenshots.py tutor scene3d   # only these
    python scripts/screenshots.py --list          # what each one runs

Each screenshot is a recipe: the `robotmaze` command that records it (into a temporary
folder, so no file of the repository but the PNG is written), the step the time cursor is
put on, and the blueprint the recording opens with. `scripts/screenshot.py` takes the
picture in the real viewer, headless. `docs/screenshots.json` keeps, for each PNG, a digest
of the blueprint it was made with (`blueprint_digest`: a canonical form of the blueprint
objects, without their random ids), so that `tests/test_screenshots.py` fails when the
code's blueprint changes and the screenshot is not remade.

The experiments' recordings (experiment1, experiment2, study) take minutes to make, at a
small size. Their blueprints depend on a few facts of the run (the best run's seed, the
sequences recorded, the PCA cloud's corners): `BUILDERS` builds each from the facts its
recipe's run produces, with the experiments' own blueprint functions.
"""

from __future__ import annotations

import argparse
import dataclasses
import enum
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
MANIFEST = DOCS / "screenshots.json"
SHOT = ROOT / "scripts" / "screenshot.py"
WINDOW_SIZE = "1600x1000"
APPLICATION_ID = "robotmaze"  # The recordings' (`recording.streams.recording_file`).
# Numbers of a recorded blueprint (camera positions [m or PCA units], shares) that differ by
# less than this, relatively and absolutely, are the same layout.
LAYOUT_TOLERANCE = 1e-3


@dataclasses.dataclass(frozen=True)
class Recipe:
    """How one screenshot is made.

    Attributes:
      png: its file name in docs/.
      command: the `robotmaze` arguments that record it; "{rrd}" and "{tmp}" are replaced
        by the recording's path and the temporary folder.
      step: where the time cursor is put.
      cost: "seconds" or "minutes", for `--list`.
    """

    png: str
    command: tuple[str, ...]
    step: int
    cost: str = "seconds"


def _words(command: str) -> tuple[str, ...]:
    return tuple(command.split())


# The experiments' recipes run at a small size (a picture shows the layout, not the
# numbers): 50,000 tutor steps (the default configs train on 45,000), two ESNs (one cued
# in experiment 2), closed loops of 2,500 steps, the study's analysis on 3,600 steps and
# its paper's-training row on the uncued config (so those runs are not made twice).
SMALL_RUN = "--steps 50000 --closed-loop-steps 2500"
RECIPES = {
    "tutor": Recipe(
        "tutor_recording.png", _words("rollout --steps 3000 --rrd {rrd} --quiet"), 1500
    ),
    "scene3d": Recipe(
        "scene3d_recording.png",
        _words("rollout --robot heavy --steps 1600 --rrd {rrd} --quiet"),
        1500,
    ),
    "experiment1": Recipe(
        "experiment1_recording.png",
        _words(
            f"experiment1 {SMALL_RUN} --runs 2 --analysis-steps 0 "
            "--rrd {rrd} --out {tmp}/experiment1.json"
        ),
        2000,
        "minutes",
    ),
    "experiment2": Recipe(
        "experiment2_recording.png",
        _words(f"experiment2 {SMALL_RUN} --runs 1 --rrd {{rrd}} --out {{tmp}}/experiment2.json"),
        2000,
        "minutes",
    ),
    "study": Recipe(
        "study_recording.png",
        _words(
            f"study {SMALL_RUN} --runs 2 --cued-runs 1 --analysis-steps 3600 "
            "--paper-config uncued_blend --rrd {rrd} --out {tmp}/study.json --quiet"
        ),
        1200,
        "minutes",
    ),
}


def _rollout_blueprint(robot: str) -> Callable[[], Any]:
    """The blueprint `robotmaze rollout --robot ROBOT` writes, as `rollout_log.write_rollout`
    builds it (the 3D scene on, following the robot: the command records the bodies'
    poses). Keep the two alike."""

    def build() -> Any:
        from robotmaze.recording import rollout_views

        return rollout_views.rollout_blueprint(scene=True, robot=robot)

    return build


def _experiment1_blueprint() -> Any:
    """The blueprint of the recipe's experiment 1: its best run is seed 0, its worst seed 1
    (both alternate; seed 0 has the lower NRMSE), on the reference robot."""
    from robotmaze.experiments import experiment1_recording

    return experiment1_recording.experiment1_blueprint(0, 1, robot="reference")


def _experiment2_blueprint() -> Any:
    """The blueprint of the recipe's experiment 2: the default sequences, every rollout
    recorded (the cued ESN's and the uncued control's), on the reference robot."""
    from robotmaze.experiments import experiment2, experiment2_recording

    rollouts = [
        *(f"cued/{n}" for n in experiment2.DEFAULT_SEQUENCES),
        *(f"uncued/{n}" for n in experiment2.DEFAULT_CONTROL_SEQUENCES),
    ]
    return experiment2_recording.experiment2_blueprint(
        experiment2.DEFAULT_SEQUENCES, rollouts, robot="reference"
    )


# The (min, max) corners of the PCA projection of the recipe's study (its best uncued run,
# seed 0, analysed over 3,600 steps), to 4 digits: they place the PCA view's camera.
STUDY_PCA_CLOUD = ((-7.693, -5.048, -2.496), (5.461, 5.768, 6.153))


def _study_blueprint() -> Any:
    """The blueprint of the recipe's study: its sequences (the cued ESN's) and the control
    sequences (the uncued ESN's), the 3D scenes on the reference robot, the PCA camera on
    `STUDY_PCA_CLOUD`."""
    import numpy as np

    from robotmaze.experiments import study, study_recording
    from robotmaze.recording.rollout_views import MAZE_SIZE_M

    rollouts = sorted(
        [*(f"cued/{n}" for n in study.SEQUENCES), *(f"uncued/{n}" for n in study.CONTROL_SEQUENCES)]
    )
    cloud = (np.array(STUDY_PCA_CLOUD[0]), np.array(STUDY_PCA_CLOUD[1]))
    return study_recording.study_blueprint(
        MAZE_SIZE_M, cloud, rollouts, scene=True, robot="reference"
    )


# name -> the blueprint its recording opens with, built without running anything (for the
# experiments, from the layout their recipe's run produces).
BUILDERS: dict[str, Callable[[], Any]] = {
    "tutor": _rollout_blueprint("reference"),
    "scene3d": _rollout_blueprint("heavy"),
    "experiment1": _experiment1_blueprint,
    "experiment2": _experiment2_blueprint,
    "study": _study_blueprint,
}


def _canonical(value: Any) -> Any:
    """A JSON-able form of a blueprint object tree: views, containers and panels by their
    attributes (random ids left out), archetypes by their components' values."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, uuid.UUID):
        return None
    if isinstance(value, enum.Enum):
        return f"{type(value).__name__}.{value.name}"
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if hasattr(value, "as_component_batches"):  # An archetype (eye controls, axes, ...).
        return {
            "archetype": type(value).__name__,
            "components": {
                str(batch.component_descriptor()): batch.as_arrow_array().to_pylist()
                for batch in value.as_component_batches()
            },
        }
    if hasattr(value, "__dict__") and type(value).__module__.startswith("rerun.blueprint"):
        fields = {k: v for k, v in vars(value).items() if k not in ("id", "_blueprint_path")}
        return {"type": type(value).__name__, **_canonical(fields)}
    return str(value)


def blueprint_digest(blueprint: Any) -> str:
    """The sha256 of a blueprint's canonical form (`_canonical`): equal for blueprints built
    alike, different when a view, title, share, camera or property changes."""
    text = json.dumps(_canonical(blueprint), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def digests() -> dict[str, str]:
    """Each screenshot's blueprint digest from the code as it is."""
    return {name: blueprint_digest(build()) for name, build in BUILDERS.items()}


_ID = re.compile(r"^(?:(container|view)/)?([0-9a-f]{8}(?:-[0-9a-f]{4}){3}-[0-9a-f]{12})$")
_PANELS = ("/viewport", "/time_panel", "/blueprint_panel", "/selection_panel")
# The blueprint store's index and row-id columns, not the layout.
_NOT_LAYOUT = re.compile(r"^(blueprint|log_time|rerun\..*)$")


def recorded_layout(path: Path) -> dict[str, Any]:
    """The blueprint stored in the .rrd or .rbl file at `path` as a tree: the viewport, its
    containers and views (each with its properties), the panels, with the references by
    random id replaced by what they refer to, so that two files are equal here when their
    layouts are."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    entities: dict[str, dict[str, Any]] = {}
    for entry in reader.blueprints():
        for chunk in reader.store(store=entry).stream():
            batch = chunk.to_record_batch()
            last = {n: batch.column(n).to_pylist()[-1] for n in batch.schema.names}
            props = {k: v for k, v in last.items() if not _NOT_LAYOUT.match(k)}
            entities.setdefault(chunk.entity_path, {}).update(props)

    def node(kind: str, ident: str) -> dict[str, Any]:
        root = f"/{kind}/{ident}"
        found: dict[str, Any] = {"kind": kind, **resolved(entities.get(root, {}))}
        for name, props in sorted(entities.items()):
            if name.startswith(root + "/"):  # The view's properties (eye, axes, ...).
                found[name.removeprefix(root + "/")] = resolved(props)
        return found

    def resolved(value: Any) -> Any:
        if isinstance(value, list) and len(value) == 16 and all(isinstance(b, int) for b in value):
            value = str(uuid.UUID(bytes=bytes(value)))  # An id stored as its 16 bytes.
        if isinstance(value, str) and (match := _ID.match(value)):
            kinds = [match.group(1)] if match.group(1) else ["container", "view"]
            for kind in kinds:
                if f"/{kind}/{match.group(2)}" in entities:
                    return node(kind, match.group(2))
            return None
        if isinstance(value, list):
            return [resolved(v) for v in value]
        if isinstance(value, dict):
            return {k: resolved(v) for k, v in value.items()}
        return value

    return {name: resolved(entities[name]) for name in _PANELS if name in entities}


def layout_difference(a: Any, b: Any, where: str = "", tolerance: float = LAYOUT_TOLERANCE) -> str:
    """Where two `recorded_layout` trees first differ, and how ("" if nowhere), numbers
    compared within `tolerance` (relative and absolute)."""
    if isinstance(a, float | int) and isinstance(b, float | int) and not isinstance(a, bool):
        close = math.isclose(a, b, rel_tol=tolerance, abs_tol=tolerance)
        return "" if close else f"{where}: {a!r} != {b!r}"
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return f"{where}: keys {sorted(a.keys() ^ b.keys())}"
        found = (layout_difference(a[k], b[k], f"{where}/{k}", tolerance) for k in a)
        return next((d for d in found if d), "")
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{where}: {len(a)} != {len(b)} items"
        pairs = enumerate(zip(a, b, strict=True))
        found = (layout_difference(x, y, f"{where}[{i}]", tolerance) for i, (x, y) in pairs)
        return next((d for d in found if d), "")
    return "" if a == b else f"{where}: {a!r} != {b!r}"


def same_layout(a: Any, b: Any, tolerance: float = LAYOUT_TOLERANCE) -> bool:
    """Whether two `recorded_layout` trees are equal, numbers within `tolerance`."""
    return not layout_difference(a, b, tolerance=tolerance)


def check_recorded(name: str, rrd: Path, tmp: Path) -> None:
    """Fails unless the recording at `rrd` opens with the blueprint `BUILDERS[name]` builds
    (the digest noted is then the picture's)."""
    rbl = tmp / f"{name}.rbl"
    BUILDERS[name]().save(APPLICATION_ID, str(rbl))
    difference = layout_difference(recorded_layout(rrd), recorded_layout(rbl))
    if difference:
        raise SystemExit(
            f"{name}: the recipe's recording has another layout than BUILDERS[{name!r}] "
            f"builds (recorded != built at {difference}): make the builder describe the "
            "recipe's run"
        )


def read_manifest() -> dict[str, dict[str, Any]]:
    return json.loads(MANIFEST.read_text()) if MANIFEST.is_file() else {}


def remake(name: str, manifest: dict[str, dict[str, Any]], keep: Path | None = None) -> None:
    """Records `name`'s recipe in a temporary folder, takes its screenshot into docs/ and
    notes its blueprint digest in `manifest`; the recording is copied into `keep` if
    given."""
    recipe = RECIPES[name]
    robotmaze = [sys.executable, "-m", "robotmaze"]
    with tempfile.TemporaryDirectory(prefix=f"screenshot-{name}-") as tmp:
        rrd = Path(tmp) / f"{name}.rrd"
        words = [w.format(rrd=rrd, tmp=tmp) for w in recipe.command]
        print(f"{name}: robotmaze {' '.join(words)}", flush=True)
        subprocess.run([*robotmaze, *words], check=True, cwd=tmp)
        check_recorded(name, rrd, Path(tmp))
        if keep is not None:
            keep.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(rrd, keep / rrd.name)
        out = DOCS / recipe.png
        shot = [sys.executable, str(SHOT), str(rrd), "--step", str(recipe.step)]
        subprocess.run([*shot, "--out", str(out), "--window-size", WINDOW_SIZE], check=True)
    manifest[name] = {
        "png": recipe.png,
        "command": "robotmaze " + " ".join(recipe.command),
        "step": recipe.step,
        "window_size": WINDOW_SIZE,
        "blueprint_sha256": blueprint_digest(BUILDERS[name]()),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help=f"of {', '.join(RECIPES)} (default: all)")
    parser.add_argument("--list", action="store_true", help="say what each one runs, and stop")
    parser.add_argument(
        "--keep", type=Path, help="keep the recordings in this folder (to open their other tabs)"
    )
    args = parser.parse_args()
    unknown = [n for n in args.names if n not in RECIPES]
    if unknown:
        parser.error(f"unknown screenshots {', '.join(unknown)}; choose from {', '.join(RECIPES)}")
    if args.list:
        for name, recipe in RECIPES.items():
            print(f"{name:12s} docs/{recipe.png:28s} robotmaze {' '.join(recipe.command)} "
                  f"(step {recipe.step}; {recipe.cost})")  # fmt: skip
        return 0
    os.environ.setdefault("MUJOCO_GL", "egl")
    manifest = read_manifest()
    for name in args.names or list(RECIPES):
        remake(name, manifest, args.keep)
        text = json.dumps(dict(sorted(manifest.items())), indent=2) + "\n"
        tmp = MANIFEST.with_suffix(".json.tmp")
        tmp.write_text(text)
        os.replace(tmp, MANIFEST)  # After each one: a later failure keeps what was made.
    return 0


if __name__ == "__main__":
    sys.exit(main())
