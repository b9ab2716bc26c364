"""What goes to Rerun: rollouts, analyses and their default blueprints, logged in columns.

Imports: the world, control, analysis and the base modules; never experiments.
"""
