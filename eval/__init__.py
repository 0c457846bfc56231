"""Evaluation: metrics (pure functions of episode records), episode sets, the bench runner."""
