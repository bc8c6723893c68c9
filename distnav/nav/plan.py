"""The plan of an any-goal navigator (:mod:`distnav_runtime.plan`, shared with the robot-side runtime)."""

from distnav_runtime.plan import Plan, PlanError, Replanner, door_between, plan_route  # noqa: F401 (re-exported)
