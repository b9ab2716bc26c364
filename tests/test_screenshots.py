"""The README's screenshots against the blueprints they were made with: a blueprint changed
in the code and a screenshot not remade (`python scripts/screenshots.py NAME`) fails here.

Cheap: the blueprints are built as objects and digested (`screenshots.blueprint_digest`);
no recording is made and no viewer runs.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_PNG_BYTES = 800_000  # The README's pictures stay small.


def _script():
    spec = importlib.util.spec_from_file_location(
        "screenshots", ROOT / "scripts" / "screenshots.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # Its dataclasses look their module up there.
    spec.loader.exec_module(module)
    return module


screenshots = _script()
MANIFEST = json.loads(screenshots.MANIFEST.read_text())


def test_every_screenshot_has_a_recipe_and_an_entry():
    pngs = {path.name for path in screenshots.DOCS.glob("*.png")}
    assert pngs == {recipe.png for recipe in screenshots.RECIPES.values()}
    assert set(MANIFEST) == set(screenshots.RECIPES)
    assert {entry["png"] for entry in MANIFEST.values()} == pngs


@pytest.mark.parametrize("name", sorted(screenshots.RECIPES))
def test_the_screenshot_was_made_with_the_blueprint_in_the_code(name):
    made_with = MANIFEST[name]["blueprint_sha256"]
    assert made_with == screenshots.blueprint_digest(screenshots.BUILDERS[name]()), (
        f"docs/{MANIFEST[name]['png']} was made with another blueprint than the code's: "
        f"run python scripts/screenshots.py {name}"
    )


def test_the_digest_sees_layout_changes_and_ignores_random_ids():
    from robotmaze.recording import rollout_views

    digest = screenshots.blueprint_digest
    base = digest(rollout_views.rollout_blueprint(scene=True))
    assert digest(rollout_views.rollout_blueprint(scene=True)) == base  # New ids, same layout.
    assert digest(rollout_views.rollout_blueprint(scene=False)) != base
    assert digest(rollout_views.rollout_blueprint(scene=True, robot="heavy")) != base
    assert digest(rollout_views.rollout_blueprint(scene=True, maze_size=(3.0, 5.5))) != base


def test_every_recipe_is_a_command_the_parser_takes(tmp_path):
    from robotmaze.cli import build_parser

    parser = build_parser()
    for name, recipe in screenshots.RECIPES.items():
        words = [w.format(rrd=tmp_path / f"{name}.rrd", tmp=tmp_path) for w in recipe.command]
        args = parser.parse_args(words)
        assert str(args.rrd) == str(tmp_path / f"{name}.rrd")


def test_a_recorded_layout_is_the_blueprint_saved_whatever_its_ids(tmp_path):
    from robotmaze.recording import rollout_views

    def layout(name, **options):
        path = tmp_path / f"{name}.rbl"
        rollout_views.rollout_blueprint(**options).save(screenshots.APPLICATION_ID, str(path))
        return screenshots.recorded_layout(path)

    base = layout("a", scene=True, robot="heavy")
    tree = json.dumps(base)
    assert "sensors (1 = nothing in range)" in tree and "chassis_visual" in tree
    assert screenshots.same_layout(base, layout("b", scene=True, robot="heavy"))
    assert not screenshots.same_layout(base, layout("c", scene=True, robot="reference"))
    assert not screenshots.same_layout(base, layout("d", scene=True, robot="heavy",
                                                     maze_size=(3.0, 5.5)))  # fmt: skip
    # Numbers (bounds, camera, shares) equal within the tolerance are the same layout.
    tolerance = screenshots.LAYOUT_TOLERANCE
    assert _scaled(base, 1 + tolerance / 10) != base
    assert screenshots.same_layout(base, _scaled(base, 1 + tolerance / 10))
    assert not screenshots.same_layout(base, _scaled(base, 1 + tolerance * 10))


def _scaled(tree, factor):
    """`tree` with every float multiplied by `factor`."""
    if isinstance(tree, float):
        return tree * factor
    if isinstance(tree, list):
        return [_scaled(v, factor) for v in tree]
    if isinstance(tree, dict):
        return {k: _scaled(v, factor) for k, v in tree.items()}
    return tree


def test_the_screenshots_are_small_pngs():
    for path in screenshots.DOCS.glob("*.png"):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert path.stat().st_size <= MAX_PNG_BYTES, path
