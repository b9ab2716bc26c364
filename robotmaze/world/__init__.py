"""The world: the figure-eight maze, the robot, and the dm-control task that joins them.

`geometry` (small 2D/3D helpers), `maze` (the arena's walls, zones and tutor walls, read from
its MJCF), `robot` (the robot contract, read from a robot's compiled model), `variations`
(perturbations of a robot without a new file), `itinerary` (zones -> stem passes, decisions,
tutor walls and cues), `trajectory` (one array per quantity of a run), `wiring` (where the
robot and walls are in the composed model) and `task` (the `base.Task`, its `Physics` and
`load`).

Imports: only `robotmaze.errors`, `robotmaze.files` and the world itself. The world knows
nothing of controllers, reservoirs or experiments.
"""
