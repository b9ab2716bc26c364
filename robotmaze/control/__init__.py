"""Controllers and the loop that runs them: the drive, the Braitenberg tutor, the ESN policy
and `rollout` (a policy in an environment for N steps, and its summary).

Imports: the world, the reservoir and the base modules.
"""
