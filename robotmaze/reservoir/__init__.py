"""The Echo State Network: its configuration, the network, its file, its scores.

Imports: the world's constants (sensor and cue counts, angle wrapping) and the base modules;
never the controllers, learning, analysis, recording or experiments.
"""
