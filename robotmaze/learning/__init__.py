"""From the tutor to a trained ESN: tutor datasets (`dataset`) and training (`training`).

Imports: the world, the reservoir, control and the base modules.
"""
