"""The study's experiments as library functions; the CLI exposes each of them.

`closed_loop` (a trained ESN driving alone, the sequences asked of it), `runs` (many seeds in
worker processes, collected as they complete: the one parallel seam), `summaries` (mean and
variance, formatting, "does this run follow the sequence", keep the best run), `paper` (the
paper's reported numbers, typed once), `experiment1` (implicit memory), `experiment2` (cues),
`robustness` + `robustness_report` (bodies and noise), `reservoir_analysis` (the analysis of a
model file), `study` + `study_report` + `study_recording` (all of it, against the paper).

Imports: every lower layer (world, reservoir, control, learning, analysis, recording).
"""
