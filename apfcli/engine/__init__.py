"""The simulation engine: a batch of R robots in one scene stepped in lockstep (one robot is the batch of
one), the world's geometry and queries, the kinematic limits, and the recorders.

Layers, each importing only those below it: :mod:`~apfcli.engine.geometry` (point and segment kernels,
one epsilon) and :mod:`~apfcli.engine.kinematics` (the robots' limits) below the planners;
:mod:`~apfcli.engine.world` (static geometry, moving discs, queries for many robots at once);
:mod:`~apfcli.engine.recorders` (full trajectories or outcomes only); :mod:`~apfcli.engine.simulator`
(the lockstep step and the entry points ``simulate`` and ``simulate_many``).
"""
