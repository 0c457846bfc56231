"""World-seed ranges: training, validation and the held-out benchmark never overlap."""

TRAIN_SEED_LIMIT = 2**30
"""Training resets draw world seeds from [0, TRAIN_SEED_LIMIT)."""
BENCHMARK_SEED_BASE = 2**31
"""Held-out benchmark episode i of a tier uses world seed BENCHMARK_SEED_BASE + i."""
VALIDATION_SEED_BASE = 2**31 + 1_000_000
"""Validation episode i (evaluation while training) uses VALIDATION_SEED_BASE + i."""
