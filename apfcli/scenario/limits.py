"""Bounds on the input apf accepts, in one place, so that no scenario that validates can exhaust memory,
hang or overflow in the simulator (docs/scenario-format.md, "Limits").

Validation derives the work a scenario implies and refuses what exceeds these limits, naming the field,
the estimate and the limit (``sim.dt: 1e-06 s gives 3.0e+08 steps; at most 1e+07``).

| limit | value | applies to | why |
|---|---|---|---|
| ``MAX_FILE_BYTES`` | 5 000 000 bytes | a scenario file, a ``--set`` value | read with this byte bound whatever the file; devices and FIFOs are refused before reading |
| ``MAX_EXPANDED_NODES`` | 200 000 | YAML nodes after expanding aliases | alias bombs |
| ``MAX_COORDINATE`` | 1e6 m | every coordinate, length and waypoint time: bounds, points, radii, sizes, tolerances | beyond it, squared distances lose every digit that decides a collision and geometry code warns or overflows |
| ``MAX_SPEED`` | 1e4 m/s | ``robot.max_speed``, each component of a moving disc's ``velocity`` | an absurd speed crosses the workspace many times per step |
| ``MAX_STEPS`` | 1e7 | ``sim.max_time / sim.dt`` and ``sim.stuck_time / sim.dt`` | the simulator keeps one row per step (tens of bytes each) |
| ``MAX_BOUNCES_PER_STEP`` | 2 | a bouncing disc: ``(|vx|/span_x + |vy|/span_y) · dt``, span = workspace width (height) less the disc's diameter | every wall hit within a step is a kink that the collision check resolves one by one |
| ``MAX_REFERENCE_CORNERS`` | 400 000 | an upper estimate of the corners of the inflated static obstacles: 32 per circle, 9 per polygon vertex plus 32 per polygon (rectangles: 4 vertices) | the shortest reference path of docs/metrics.md is a visibility graph over these corners; its candidate edges are found through spatial indexes, so time and memory grow about linearly (9 000 circles: about 290 000 corners, 15 s of CPU and under 400 MB; 12 500 circles fit the limit) |
| ``MAX_NAME_LENGTH`` | 100 characters | ``name``, compare ``label``, target ``name`` | names become file and folder names (255 bytes at most on common file systems, with suffixes added) |
"""

from __future__ import annotations

MAX_FILE_BYTES = 5_000_000
MAX_EXPANDED_NODES = 200_000
MAX_COORDINATE = 1e6
MAX_SPEED = 1e4
MAX_STEPS = 10_000_000
MAX_BOUNCES_PER_STEP = 2
MAX_NAME_LENGTH = 100
MAX_REFERENCE_CORNERS = 400_000
CORNERS_PER_CIRCLE = 32  # metrics.py approximates inflated arcs by 8 chords per quarter circle
CORNERS_PER_POLYGON_VERTEX = 9  # the vertex and the chords of its rounded (inflated) corner
CORNERS_PER_POLYGON = 32  # a full turn of rounded corners

# Planner parameters (their Fields in apfcli/planners/ state each bound and why): a gain beyond 1e6 asks
# for speeds far past every speed limit; windows, horizons and memories beyond these cost time or memory
# for nothing a run of at most MAX_STEPS steps could use.
MAX_GAIN = 1e6
MAX_PLANNER_TIME = 1e3  # s: time windows and look-ahead horizons
MAX_WINDOW_CALLS = 100_000  # planner calls in a window or a memory
