"""The study's experiments as library functions: experiment 1 (implicit memory), experiment 2
(cues), robustness over bodies and noise, the reservoir analysis of a model file, and the
whole study. The CLI exposes each of them.

Imports: every lower layer (world, reservoir, control, learning, analysis, recording).
"""
