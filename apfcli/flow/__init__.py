"""Potential-flow mathematics of the `potential-flow` planner (Hu, Li & Cao 2017; docs/algorithms.md §2, §6.3, §6.9).

:mod:`apfcli.flow.elements` holds the paper's elements (sink, circle theorem, doublets, Zhukovsky ellipses,
corrections, vortices, the weighted superposition of §2.8) as vectorized functions of complex positions;
:mod:`apfcli.flow.panels` the panel method (source panels, one vortex per body, compensating source).  Both
return conjugate complex velocities ``c = u - iv`` (docs/algorithms.md §0), as do :mod:`apfcli.flow.bodies`
(the static bodies that carry vortices) and :mod:`apfcli.flow.moving` (moving discs as Zhukovsky
ellipses). This package is mathematics only: no planner objects. The planner's obstacle models, which
read its parameters, are built on it in :mod:`apfcli.planners.potential_flow` (``panel_field``,
``ellipse_model``). Importing this package loads numpy only.
"""

from apfcli.flow.elements import Ellipse, FlowObstacles, fit_ellipse, superposed_velocity
from apfcli.flow.panels import Boundary, PanelModel

__all__ = ["Boundary", "Ellipse", "FlowObstacles", "PanelModel", "fit_ellipse", "superposed_velocity"]
