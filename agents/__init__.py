"""Agents of mjnav: they see observations (TensorDicts), never the simulator."""
