"""Trainers: the paper's DQN (:mod:`mjnav.training.dqn`) and tabular Q-learning
(:mod:`mjnav.training.qlearning`). Nothing below this layer imports it."""
