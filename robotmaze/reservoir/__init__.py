"""The Echo State Network: its configuration, the network, its readout, its file, its scores.

- `config`: `EsnConfig` (hyperparameters, `cued`), the presets (`presets/esn_*.toml`) and
  `load_config` for a preset name or a TOML file that overrides one.
- `network`: `NoisyReservoir` (ReservoirPy 0.4's node with 0.3's noise) and `Esn` (reservoir
  plus readout: `fit`, `run`, `step`, `save`, `load`).
- `readout`: the readout as data (`Readout`), the ridge sums it is solved from (`RidgeSums`,
  accumulated in chunks and over runs) and the kept training samples (`TrainingSet`).
- `targets`: what the readout outputs (the heading, or its cos and sin); `series`: the
  checks of the input and heading series; `model_file`: the .npz model format;
  `metrics`: the open-loop scores.

Imports: the world's constants (sensor and cue counts, angle wrapping) and the base modules;
never the controllers, learning, analysis, recording or experiments.
"""
