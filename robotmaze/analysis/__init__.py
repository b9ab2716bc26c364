"""Where the memory lives: labels of each step, PCA of the reservoir states, decoding of the
next decision from states and sensors, figures and the markdown report.

Imports: the world, the reservoir, control, learning and the base modules; never recording
(Rerun views of an analysis live in `recording`) or experiments.
"""
