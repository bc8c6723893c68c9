"""Gymnasium wrappers of :class:`distnav.env.NavEnv` for learners that take an env's observation as it is.

:class:`RobotFrameGoal` gives such a learner (Stable-Baselines3's, CleanRL's) the goal input distnav's own
any-goal heads read: the goal in the robot's frame as distance and bearing (PointNav's GPS+compass goal, in
habitat-lab's polar format) instead of the paper's global goal pose, from which a memoryless policy cannot tell
where the goal lies from where it stands.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from distnav.config import ModelConfig

POLAR_FEATURES = 5
"""(ρ/s, cos φ, sin φ, cos θ, sin θ): the length of :func:`polar_goal`."""


def polar_goal(goal, pose, goal_scale: float = ModelConfig.goal_scale) -> np.ndarray:
    """Global goal (x, y, θ) seen from ``pose`` (x, y, θ) → (ρ/s, cos φ, sin φ, cos θ_r, sin θ_r): its distance
    ρ (over ``goal_scale``) and bearing φ in the robot's frame (x forward, y left), and its heading relative to
    the robot's; the bearing is (0, 0) at ρ = 0. The numbers :func:`distnav.model.polar_features` of
    :func:`distnav.model.robot_frame` gives a head."""
    gx, gy, gt = (float(v) for v in goal)
    px, py, pt = (float(v) for v in pose)
    dx, dy = gx - px, gy - py
    forward, left = np.cos(pt) * dx + np.sin(pt) * dy, np.cos(pt) * dy - np.sin(pt) * dx
    rho = float(np.hypot(forward, left))
    safe = max(rho, 1e-6)
    return np.array([rho / goal_scale, forward / safe, left / safe, np.cos(gt - pt), np.sin(gt - pt)], np.float32)


class RobotFrameGoal(gym.Wrapper):
    """``obs["goal"]`` → :func:`polar_goal` of the goal from the pose the robot believes it has
    (``info["pose_estimate"]``: exact on the lattice, dead-reckoned from the noisy odometry under continuous
    motion); the rest of the observation, the reward and ``info`` unchanged (``info["pose"]`` stays the true pose)."""

    def __init__(self, env: gym.Env, goal_scale: float = ModelConfig.goal_scale):
        super().__init__(env)
        self.goal_scale = float(goal_scale)
        observed = env.observation_space
        assert isinstance(observed, spaces.Dict), "RobotFrameGoal wraps a NavEnv (a Dict observation)"
        box = observed["goal"]  # the goal's global bounds: ρ is at most their diagonal
        assert isinstance(box, spaces.Box)
        reach = float(np.hypot(*(box.high[:2] - box.low[:2]))) / self.goal_scale
        low = np.array([0.0, -1, -1, -1, -1], np.float32)
        high = np.array([reach, 1, 1, 1, 1], np.float32)
        self.observation_space = spaces.Dict({**observed.spaces,
                                              "goal": spaces.Box(low, high, dtype=np.float32)})

    def _seen(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> dict[str, np.ndarray]:
        return {**obs, "goal": polar_goal(obs["goal"], info["pose_estimate"], self.goal_scale)}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._seen(obs, info), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._seen(obs, info), reward, terminated, truncated, info
