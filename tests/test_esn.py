"""The ESN: presets, config files, determinism, learning, step/run agreement, model files."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from reservoirpy.nodes import Reservoir
from scipy import sparse

from robotmaze.errors import UsageError
from robotmaze.reservoir import esn as esn_module
from robotmaze.reservoir import targets
from robotmaze.reservoir.esn import (
    PRESETS,
    Esn,
    EsnConfig,
    NoisyReservoir,
    load_config,
    metrics,
    train_and_evaluate,
)

TRAIN_STEPS = 2000
TEST_STEPS = 1000

# A small reservoir that learns the synthetic task well in well under a second.
SMALL = EsnConfig(
    units=200,
    input_connectivity=0.5,
    rc_connectivity=0.1,
    noise=1e-3,
    spectral_radius=1.2,
    leak_rate=0.1,
    ridge=1e-6,
    warmup=100,
    train_steps=TRAIN_STEPS,
)


def memory_task(steps: int = TRAIN_STEPS + TEST_STEPS, seed: int = 0):
    """Sensor-like inputs and a target that needs memory.

    Inputs: 8 smooth random signals (AR(1), time constant 20 steps) around 0.5, clipped
    to [0, 1] like rangefinder values, plus a little white noise. Target: a leaky integral
    (time constant 20 steps) of input 0 minus input 7, so the current inputs alone do not
    determine it.
    """
    rng = np.random.default_rng(seed)
    kicks = rng.standard_normal((steps, 8))
    raw = np.zeros((steps, 8))
    for t in range(1, steps):
        raw[t] = 0.95 * raw[t - 1] + 0.1 * kicks[t]
    inputs = np.clip(0.5 + raw, 0.0, 1.0) + 0.01 * rng.standard_normal((steps, 8))
    target = np.zeros(steps)
    for t in range(1, steps):
        target[t] = 0.95 * target[t - 1] + 0.05 * (inputs[t, 0] - inputs[t, 7])
    return inputs, target


@pytest.fixture(scope="module")
def task():
    return memory_task()


def fitted(task, config: EsnConfig = SMALL, seed: int = 1) -> Esn:
    inputs, target = task
    return Esn(config, seed).fit(inputs, target)


# Presets and config files.


def test_presets_hold_the_paper_table():
    uncued, cued = PRESETS["uncued"], PRESETS["cued"]
    for config in (uncued, cued):
        assert config.units == 1400
        assert config.input_connectivity == 0.2
        assert config.rc_connectivity == 0.19
        assert config.noise == 1e-2
        assert config.input_scaling == 1.0
        assert config.noise_placement == "post_leak"
        assert config.bias_scaling == 0.0
        assert (config.warmup, config.train_steps) == (800, 8000)
    assert (uncued.n_inputs, uncued.cue_scaling) == (8, None)
    assert (uncued.spectral_radius, uncued.leak_rate, uncued.ridge) == (1.4, 0.0181, 4.1e-8)
    assert (cued.n_inputs, cued.cue_scaling) == (10, 10.4695)
    assert (cued.spectral_radius, cued.leak_rate, cued.ridge) == (1.505, 0.06455, 1e-3)
    assert load_config("cued") is cued


def test_toml_file_overrides_a_preset(tmp_path):
    path = tmp_path / "esn.toml"
    path.write_text('preset = "cued"\nleak_rate = 0.1\nunits = 300\nwarmup = 10\n')
    config = load_config(str(path))
    assert dataclasses.replace(PRESETS["cued"], leak_rate=0.1, units=300, warmup=10) == config
    path.write_text("ridge = 1\n")  # No preset: based on "uncued"; an integer is a number.
    assert load_config(path) == dataclasses.replace(PRESETS["uncued"], ridge=1.0)


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("leak_rat = 0.1\n", "leak_rat"),
        ("leak_rate = 'fast'\n", "leak_rate"),
        ("units = 1.5\n", "units"),
        ("leak_rate = 0.0\n", "leak_rate"),
        ('preset = "cueless"\n', "preset"),
        ("[esn]\nunits = 3\n", "esn"),
        ("units = \n", "unreadable"),
        ("cue_scaling = 5.0\n", "cue_scaling"),  # Uncued base: no cue inputs to scale.
    ],
)
def test_toml_file_refuses_bad_keys_naming_them(tmp_path, text, names):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(UsageError, match=names):
        load_config(path)


def test_unknown_preset_or_missing_file_is_a_usage_error(tmp_path):
    with pytest.raises(UsageError, match="neither an ESN preset"):
        load_config("cueed")
    with pytest.raises(UsageError, match="neither an ESN preset"):
        load_config(str(tmp_path / "missing.toml"))


def test_config_round_trips_through_json():
    for config in (*PRESETS.values(), SMALL):
        assert EsnConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    with pytest.raises(UsageError, match="missing ESN config key"):
        EsnConfig.from_dict({"units": 10})
    with pytest.raises(UsageError, match="unknown ESN config key 'sr'"):
        EsnConfig.from_dict({**SMALL.to_dict(), "sr": 1.0})


# The reservoir node.


def test_noisy_reservoir_without_noise_is_reservoirpys_reservoir(task):
    model = Esn(dataclasses.replace(SMALL, noise=0.0, bias_scaling=1.0), seed=2)
    plain = Reservoir(lr=SMALL.leak_rate, W=model.W, Win=model.Win, bias=model.bias)
    inputs = task[0][:300]
    assert np.array_equal(model.reservoir.run(inputs), plain.run(inputs))


@pytest.mark.parametrize(
    ("placement", "expected_std"), [("post_leak", 0.1), ("pre_activation", 0.05)]
)
def test_noise_placement_follows_the_documented_formula(placement, expected_std):
    # No weights, lr 0.5, state 0: one step gives noise * xi after the leak ("post_leak",
    # ReservoirPy 0.3's noise_rc) or 0.5 * tanh(noise * xi) ~ 0.5 noise xi inside it.
    units = 20_000
    node = NoisyReservoir(
        units=units,
        lr=0.5,
        W=sparse.csr_array((units, units)),
        Win=np.zeros((units, 1)),
        noise_rc=0.1,
        noise_placement=placement,
        noise_seed=0,
    )
    x = node.step(np.zeros(1))
    assert np.std(x) == pytest.approx(expected_std, rel=0.03)


# Determinism.


def test_same_seed_gives_identical_network_and_training(task):
    config = dataclasses.replace(SMALL, bias_scaling=1.0)
    a, b, c = (fitted(task, config, seed) for seed in (5, 5, 6))
    for attribute in ("Win", "bias", "Wout", "state"):
        assert np.array_equal(getattr(a, attribute), getattr(b, attribute)), attribute
        assert not np.array_equal(getattr(a, attribute), getattr(c, attribute)), attribute
    assert (a.W != b.W).nnz == 0 and np.array_equal(a.W.indices, b.W.indices)
    assert a.W.shape != c.W.shape or (a.W != c.W).nnz > 0
    assert a.readout_bias == b.readout_bias
    states_a, states_b = a.run(task[0][:50])[1], b.run(task[0][:50])[1]
    assert np.array_equal(states_a, states_b)


def test_noise_is_drawn_from_the_seed(task):
    quiet = fitted(task, dataclasses.replace(SMALL, noise=0.0), seed=5)
    noisy = fitted(task, SMALL, seed=5)
    assert np.array_equal(quiet.W.data, noisy.W.data)  # Same matrices ...
    assert not np.array_equal(quiet.state, noisy.state)  # ... different states.


# Learning.


def test_trained_esn_beats_baselines_on_held_out_data(task):
    inputs, target = task
    _, result = train_and_evaluate(inputs, target, SMALL, seed=1)
    test_target = target[TRAIN_STEPS:]
    score = result["metrics"]
    mean_baseline = metrics(test_target, np.full(TEST_STEPS, target[:TRAIN_STEPS].mean()))
    # A memoryless linear readout of the current inputs: the task needs memory.
    design = np.column_stack([np.ones(TRAIN_STEPS + TEST_STEPS), inputs])
    coef = np.linalg.lstsq(design[:TRAIN_STEPS], target[:TRAIN_STEPS], rcond=None)[0]
    memoryless = metrics(test_target, design[TRAIN_STEPS:] @ coef)
    assert score["r2"] > 0.9
    assert score["nrmse"] < 0.3 * mean_baseline["nrmse"]
    assert score["r2"] > memoryless["r2"] + 0.3
    assert result["predictions"].shape == (TEST_STEPS,)
    assert (result["train_steps"], result["test_steps"], result["seed"]) == (2000, 1000, 1)
    assert all(seconds > 0 for seconds in result["timings"].values())


def test_train_and_evaluate_leaves_the_network_at_the_end_of_training(task):
    inputs, target = task
    model, result = train_and_evaluate(inputs, target, SMALL, seed=1)
    reference = fitted(task, SMALL, seed=1)
    assert np.array_equal(model.state, reference.state)
    # The test predictions are the open-loop run continued from there; afterwards the
    # noise generator is rewound too, so closed loop proceeds as it would after fit.
    outputs, states = reference.run(inputs[TRAIN_STEPS:])
    assert np.array_equal(result["predictions"], outputs)
    assert np.array_equal(result["state_after_test"], states[-1])
    closed = [model.step(u) for u in inputs[:20]]
    fresh = fitted(task, SMALL, seed=1)
    assert closed == [fresh.step(u) for u in inputs[:20]]


def test_step_matches_run_bit_for_bit_with_noise(task):
    inputs = task[0][TRAIN_STEPS : TRAIN_STEPS + 300]
    for units in (200, 150):  # 150: rows of the state matrix not 64-byte aligned.
        config = dataclasses.replace(SMALL, units=units)
        opened, closed = fitted(task, config), fitted(task, config)
        outputs, states = opened.run(inputs)
        stepped = []
        for t, u in enumerate(inputs):
            stepped.append(closed.step(u))
            assert np.array_equal(closed.state, states[t])
        assert np.array_equal(np.array(stepped), outputs)


def test_reset_sets_the_state(task):
    model = fitted(task)
    end = model.state
    model.run(task[0][:10])
    model.reset(end)
    assert np.array_equal(model.state, end)
    model.reset()
    assert not model.state.any()
    with pytest.raises(UsageError, match="reservoir state"):
        model.reset(np.zeros(3))


def test_bad_shapes_are_usage_errors(task):
    inputs, target = task
    model = Esn(SMALL, seed=0)
    with pytest.raises(RuntimeError, match="not trained"):
        model.step(inputs[0])
    with pytest.raises(UsageError, match=r"shape \(T, 8\)"):
        model.fit(inputs[:, :7], target)
    with pytest.raises(UsageError, match="targets"):
        model.fit(inputs, target[:-1])
    with pytest.raises(UsageError, match="warmup"):
        model.fit(inputs[:50], target[:50])
    model.fit(inputs, target)
    with pytest.raises(UsageError, match=r"shape \(8,\)"):
        model.step(inputs[:2])
    with pytest.raises(UsageError, match="NaN"):
        model.run(np.full((3, 8), np.nan))
    with pytest.raises(UsageError, match="train_steps"):
        train_and_evaluate(inputs[:TRAIN_STEPS], target[:TRAIN_STEPS], SMALL, seed=0)
    with pytest.raises(UsageError, match="seed"):
        Esn(SMALL, seed=-1)


# Input scaling and bias.


def test_cue_columns_of_win_carry_the_cue_scaling():
    config = dataclasses.replace(PRESETS["cued"], units=300)
    win = Esn(config, seed=3).Win
    sensors, cues = np.abs(win[:, :8]), np.abs(win[:, 8:])
    assert set(np.unique(sensors)) == {0.0, 1.0}  # Bernoulli +-1 at density 0.2 ...
    assert set(np.unique(cues)) == {0.0, 10.4695}  # ... times the per-input scaling.
    ratio = cues[cues > 0].mean() / sensors[sensors > 0].mean()
    assert ratio == pytest.approx(10.4695)
    assert np.mean(win != 0) == pytest.approx(0.2, abs=0.02)


def test_bias_scaling_reproduces_reservoirpy_03s_bernoulli_bias():
    assert not Esn(SMALL, seed=0).bias.any()  # ReservoirPy 0.4's default: no bias.
    bias = Esn(dataclasses.replace(SMALL, bias_scaling=1.0, units=1000), seed=0).bias
    assert set(np.unique(bias)) == {-1.0, 0.0, 1.0}
    assert np.mean(bias != 0) == pytest.approx(SMALL.input_connectivity)


# Model files.


def test_save_and_load_round_trip_bit_for_bit(task, tmp_path):
    model = fitted(task)
    path = tmp_path / "models" / "esn.npz"
    model.save(path, extra={"dataset_sha256": "ab" * 32})
    loaded = Esn.load(path)
    assert loaded.config == model.config and loaded.seed == model.seed
    assert loaded.metadata["extra"] == {"dataset_sha256": "ab" * 32}
    assert loaded.metadata["reservoirpy_version"] == "0.4.2"
    for attribute in ("Win", "bias", "Wout", "state"):
        assert np.array_equal(getattr(loaded, attribute), getattr(model, attribute)), attribute
    assert np.array_equal(loaded.W.toarray(), model.W.toarray())
    inputs = task[0][TRAIN_STEPS : TRAIN_STEPS + 200]
    out_saved, states_saved = model.run(inputs)  # Noise on: the generator state is saved too.
    out_loaded, states_loaded = loaded.run(inputs)
    assert np.array_equal(out_saved, out_loaded) and np.array_equal(states_saved, states_loaded)
    assert [model.step(u) for u in inputs[:5]] == [loaded.step(u) for u in inputs[:5]]
    assert [p.name for p in path.parent.iterdir()] == ["esn.npz"]  # No temporary left.


def test_save_needs_a_trained_readout(tmp_path):
    with pytest.raises(RuntimeError, match="not trained"):
        Esn(SMALL, seed=0).save(tmp_path / "esn.npz")


@pytest.fixture
def saved_model(task, tmp_path) -> Path:
    path = tmp_path / "esn.npz"
    fitted(task).save(path)
    return path


@pytest.mark.parametrize("kept", [0.001, 0.5, 0.999])
def test_load_refuses_a_truncated_file(saved_model, kept):
    data = saved_model.read_bytes()
    saved_model.write_bytes(data[: int(len(data) * kept)])
    with pytest.raises(UsageError, match="unreadable ESN model file"):
        Esn.load(saved_model)


def test_load_refuses_an_npz_with_other_keys(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, weights=np.ones(3), labels=np.arange(3))
    with pytest.raises(UsageError, match=r"not an ESN model file.*missing: W_data"):
        Esn.load(path)


def test_load_refuses_a_text_file_and_a_missing_file(tmp_path):
    path = tmp_path / "esn.npz"
    path.write_text("this is not a model\n")
    with pytest.raises(UsageError, match=r"not an \.npz archive"):
        Esn.load(path)
    with pytest.raises(UsageError, match="no such ESN model file"):
        Esn.load(tmp_path / "missing.npz")


def test_load_refuses_misshapen_or_foreign_entries(saved_model, tmp_path):
    with np.load(saved_model) as archive:
        arrays = dict(archive)
    cases = {
        "Win has shape": {"Win": arrays["Win"][:, :3]},
        "W's CSR parts": {"W_indptr": arrays["W_indptr"][::-1].copy()},
        "must be finite float64": {"state": arrays["state"].astype(np.float32)},
        "metadata format": {"metadata": np.array(json.dumps({"format": "other"}))},
    }
    for message, change in cases.items():
        path = tmp_path / "broken.npz"
        np.savez(path, **{**arrays, **change})
        with pytest.raises(UsageError, match=message):
            Esn.load(path)


# Metrics.


def test_metrics_use_both_nrmse_conventions():
    y_true = np.array([0.0, 1.0, 2.0, 3.0])
    y_pred = y_true + np.array([0.1, -0.1, 0.1, -0.1])
    result = metrics(y_true, y_pred[:, None])
    assert result["rmse"] == pytest.approx(0.1)
    assert result["nrmse"] == pytest.approx(0.1 / 3.0)  # RMSE / (max - min)
    assert result["nrmse_std"] == pytest.approx(0.1 / np.std(y_true))  # RMSE / sigma
    assert result["r2"] == pytest.approx(1 - 0.04 / 5.0)  # 1 - SSE / SST
    with pytest.raises(UsageError):
        metrics(y_true, y_pred[:3])


def test_preset_files_are_package_data():
    presets = Path(esn_module.__file__).parent / "presets"
    assert sorted(p.name for p in presets.glob("esn_*.toml")) == [
        "esn_cued.toml",
        "esn_cued_physics.toml",
        "esn_uncued.toml",
        "esn_uncued_code.toml",
        "esn_uncued_physics.toml",
    ]


# The winding-free target of the cued ESN.


def test_targets_encode_and_decode_modulo_whole_turns():
    heading = np.array([0.3, -2.0, 3.0, 7.0])
    for kind in targets.TARGETS:
        encoded = targets.encode(kind, heading)
        assert encoded.shape == (4, targets.n_outputs(kind))
    wrapped = targets.decode("heading_vector", targets.encode("heading_vector", heading))
    assert np.allclose(np.angle(np.exp(1j * (wrapped - heading))), 0.0)
    assert np.array_equal(targets.decode("heading", targets.encode("heading", heading)), heading)


def test_heading_vector_target_ignores_whole_turns_the_heading_target_cannot(task):
    inputs, target = task
    # The same learnable heading plus whole turns that come and go at random: the inputs
    # carry no trace of them, as with the winding of a loop sequence with repeats.
    turns = np.cumsum(np.random.default_rng(3).random(len(target)) < 0.004) % 3
    heading = 2.0 * target / np.ptp(target) + 2 * np.pi * turns  # Spans 2 rad plus turns.
    errors = {}
    for kind in targets.TARGETS:
        config = dataclasses.replace(SMALL, target=kind)
        model, result = train_and_evaluate(inputs, heading, config, seed=1)
        assert model.Wout.shape == (SMALL.units + 8, targets.n_outputs(kind))
        errors[kind] = result["metrics"]["heading_rmse_rad"]
    assert errors["heading_vector"] < 0.2
    assert errors["heading"] > 5 * errors["heading_vector"]


def test_heading_vector_model_steps_runs_and_round_trips(task, tmp_path):
    config = dataclasses.replace(SMALL, target="heading_vector")
    inputs = task[0]
    opened, closed = fitted(task, config), fitted(task, config)
    probe = inputs[TRAIN_STEPS : TRAIN_STEPS + 100]
    headings, _ = opened.run(probe)
    assert np.array_equal(np.array([closed.step(u) for u in probe]), headings)
    assert np.all(np.abs(headings) <= np.pi)
    path = tmp_path / "vector.npz"
    opened.save(path)
    loaded = Esn.load(path)
    assert loaded.config.target == "heading_vector" and loaded.readout_bias.shape == (2,)
    assert [opened.step(u) for u in probe[:5]] == [loaded.step(u) for u in probe[:5]]


def test_unknown_target_is_refused_naming_the_choices():
    with pytest.raises(UsageError, match="'target' must be one of"):
        dataclasses.replace(SMALL, target="turn")
