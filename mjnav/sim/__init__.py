"""Simulation: tier specs, world and terrain generation, static maps and shortest
paths, the arena and robot entities, LiDAR processing and physics stepping.

This layer imports nothing of mjnav above it (tasks, front-ends, agents, eval,
training, tools); ``tests/test_layers.py`` holds that.
"""
