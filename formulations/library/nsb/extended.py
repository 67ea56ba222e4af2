"""NSB beyond the paper: many robots crossing a field, and a formation with h = 3 tasks.

Two scenario families, built from the NSB core (:mod:`formulations.nsb`) and the paper's problem
structure (:mod:`formulations.library.nsb.paper`: per-robot parameters, soft safe distance, eq. 10 cost):

- ``nsb_crossing_<n>``: n robots (any n >= 1; 3, 10, 30 registered) cross a field from west to east
  in parallel lanes, through seeded static obstacles and obstacles that move across the lanes.
  Each robot runs the paper's two tasks (motion, obstacle avoidance; M = 2 modes A and B) and
  senses the closest object within its sensing radius: an obstacle or, by default, another robot
  (``robots_as_obstacles``), whose measured position enters as a parameter. No task couples the
  robots' states, so the problem splits into one problem per robot (Remark 2; separability() is
  ""). Every layout is avoidable: the sensing radius covers the obstacle task's reaction
  distance, moving obstacles are no faster than the task can follow, and a reference supervisor
  that sees what the robots see crosses it within ``avoid_tolerance_m`` of the safe distance
  (obstacles it fails near are redrawn; ``problem.metadata["avoidable"]``, see
  :class:`~formulations.library.nsb.crossing.CrossingParams`). ``robot_task=True``
  (``nsb_crossing_h3_<n>``; 3 and 10 registered) instead adds the inter-robot collision-avoidance
  task on the neighbour's *state* (h = 3, M = 6 per robot): the robots are coupled and solved
  centralized.
- ``nsb_formation``: four robots in a rigid square formation whose centroid follows a reference
  past static and moving obstacles, with three team tasks (obstacle avoidance, rigid formation,
  centroid; h = 3, M = 6 composite tasks, Antonelli et al. 2009). The formation and centroid tasks
  couple every robot, so the priority order is a team decision: one mode group for the team, and
  the problem is centralized.

Sensing: at every sample each robot measures the objects within ``sensing_radius_m``, with
Gaussian position noise of ``noise_std_m`` per axis drawn from a generator seeded by
(``noise_seed``, sample time): the same run gives the same noise, and it does not depend on how
often measure is called. The MPC predicts a sensed object standing still (the paper) or moving at
the velocity estimated from the robot's last two measurements (``predictor="constant_velocity"``,
history kept in the run's memory).

Mode costs: composite tasks can coincide (all of them while nothing is sensed; in the formation
"formation > centroid > obstacle" and "centroid > formation > obstacle" always, since those two tasks
span the whole configuration space and the formation is invariant to translation). A tie-break
cost of ``preference_weight * rank / (M - 1)`` per second, rank the mode's place in the
supervisor's preference order (safe mode first), makes every backend pick the same representative
(1e-3 by default, as the paper scenarios' preference for B).

Logic baseline: :class:`formulations.nsb_supervisor.FiniteStateSupervisor` from the problem's own
clearances (``rule="fsm"``, default), or the paper's stateless rule for h = 2 (``rule="paper"``).
"""

from __future__ import annotations

from ...problem import Problem
from ...registry import builder, keyword_options
from .crossing import CrossingLayout, CrossingParams, build_crossing, build_crossing_from_params, generate_crossing
from .field import FieldWorld
from .formation import FormationParams, build_formation


@builder(
    "nsb",
    "{n_robots} robots crossing a field through seeded static and moving obstacles, h = 2 "
    "(M = 2 per robot), separable per robot",
    instances=(3, 10, 30),
)
@keyword_options(CrossingParams, exclude=("robot_task",))
def nsb_crossing(**overrides) -> Problem:
    """``nsb_crossing_<n_robots>``: n robots crossing the field, h = 2 (options: :class:`CrossingParams` fields)."""
    return build_crossing(**overrides)


@builder(
    "nsb",
    "{n_robots} robots crossing a field, h = 3 with inter-robot collision avoidance (M = 6 per robot), centralized",
    instances=(3, 10),
)
@keyword_options(CrossingParams, exclude=("robot_task",))
def nsb_crossing_h3(**overrides) -> Problem:
    """``nsb_crossing_h3_<n_robots>``: the crossing with the inter-robot collision task, h = 3."""
    n_robots = overrides.pop("n_robots", CrossingParams.n_robots)
    return build_crossing(n_robots, scenario=f"nsb_crossing_h3_{n_robots}", robot_task=True, **overrides)


@builder(
    "nsb",
    "4 robots in a rigid square formation past static and moving obstacles: h = 3 team tasks "
    "(obstacle, formation, centroid), M = 6, centralized",
)
@keyword_options(FormationParams)
def nsb_formation(**overrides) -> Problem:
    """``nsb_formation`` (options: :class:`FormationParams` fields)."""
    return build_formation(**overrides)


__all__ = [
    "CrossingLayout",
    "CrossingParams",
    "FieldWorld",
    "FormationParams",
    "build_crossing",
    "build_crossing_from_params",
    "build_formation",
    "generate_crossing",
    "nsb_crossing",
    "nsb_crossing_h3",
    "nsb_formation",
]
