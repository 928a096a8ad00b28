"""Closed-loop driving in the embedded simulator: a model's waypoints steer the ego through
SUMO traffic on held-out routes, scored with CARLA-leaderboard-style infractions."""

RESULTS = "closed_loop"  # the ladder folder's subfolder of closed-loop records
SCENARIO_RESULTS = "closed_loop_scenarios"  # ... and of the scenario suite's
SCRIPTED_RESULTS = "closed_loop_scripted"  # ... and of the scripted scenarios
SUITES = {"routes": RESULTS, "scenarios": SCENARIO_RESULTS, "scripted": SCRIPTED_RESULTS}
