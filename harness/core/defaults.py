"""The harness-wide defaults that more than one stage shares, each written once.

A stage's own defaults live in its config dataclass; the values here are the ones several
configs must agree on (the planner, the metrics and the simulation use the same friction
and cone linearisation unless a sweep says otherwise), so each config imports them.
"""

# Coulomb friction coefficient: the value of Borst, Fischer and Hirzinger's experiments
# ("Grasping the dice by dicing the grasp", 2003); Watcharawisetkul's 10 deg half-angle is
# mu = 0.176 (harness plan --half-angle 10).
MU = 0.5
# Edges m of the linearised friction cone (an inscribed polygon, so epsilon is
# under-estimated; docs/metrics.md measures the gap to the circular cone).
CONE_EDGES = 8
# kg/m^3: a household plastic / wood middle value for objects whose material is unknown
# (docs/protocol.md).
DENSITY = 500.0
