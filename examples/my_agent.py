"""A new agent in a few lines: steer towards the goal, stop when something is close ahead.

Run it on the benchmark with::

    mjnav bench --tier low --agents examples.my_agent:make_policy --episodes 5

Any module that maps a TensorDict with ``observation`` (the 12-value state) to one
with ``action`` (0 forward, 1 left, 2 right, 3 stop) plugs in the same way.

An agent that wants more than the 12 values declares the blocks it reads in an
``observations`` attribute; the bench then builds its environment with them (see
``make_subgoal_policy``: it steers towards the sub-goal on the static map's shortest
path, the knowledge A* plans with)::

    mjnav bench --tier low --agents examples.my_agent:make_subgoal_policy --episodes 5
"""

import torch
from tensordict.nn import TensorDictModule


def goal_seeker(observation: torch.Tensor) -> torch.Tensor:
    """observation[0] is the free range ahead / 6 m, observation[9] the heading error / pi."""
    heading_error, ahead = observation[..., 9], observation[..., 0]
    turn = torch.where(heading_error > 0, 1, 2)  # goal to the left: turn left
    forward = torch.where(ahead * 6.0 > 0.6, 0, 3)  # something within 0.6 m: stop
    return torch.where(heading_error.abs() > 0.05, turn, forward)


def make_policy(tier: str = "medium") -> TensorDictModule:
    """The factory ``mjnav bench --agents examples.my_agent:make_policy`` calls."""
    return TensorDictModule(goal_seeker, in_keys=["observation"], out_keys=["action"])


def subgoal_seeker(observation: torch.Tensor, subgoal: torch.Tensor) -> torch.Tensor:
    """subgoal[1], subgoal[2]: sine and cosine of the sub-goal's bearing from the heading."""
    sin, cos, ahead = subgoal[..., 1], subgoal[..., 2], observation[..., 0]
    turn = torch.where(sin > 0, 1, 2)
    forward = torch.where(ahead * 6.0 > 0.6, 0, 3)
    return torch.where(cos < 0.995, turn, forward)


def make_subgoal_policy(tier: str = "medium") -> TensorDictModule:
    """A goal seeker that follows the sub-goal instead of the straight line to the goal."""
    policy = TensorDictModule(subgoal_seeker, in_keys=["observation", "subgoal"], out_keys=["action"])
    policy.observations = ("subgoal",)  # the blocks this agent reads: the bench builds them
    return policy
