"""Training of the paper's DQN from TorchRL parts, with checkpoints, resume and validation.

Laid out like TorchRL's ``sota-implementations/dqn``: :mod:`.config` (DQNConfig,
every field citing the paper's Table 1 or saying it is not in it),
:mod:`.factories` (env, exploration, collector, replay buffer, loss, optimiser),
:mod:`.loop` (:func:`train`), and the run's files: :mod:`.checkpoint`,
:mod:`.logs`, :mod:`.curves`; :mod:`.validation` scores the policy on validation
worlds while training. The policy itself is :mod:`mjnav.agents.dqn`.

Wiring (nothing of it rewritten by hand): ``MLP`` 12-128-64-32-4 with ReLU inside a
``QValueActor``; ``EGreedyModule`` for exploration, its epsilon set once per
finished episode (1.0, times 0.995 per episode, floored at 0.05: paper Table 1);
a ``Collector`` over :func:`mjnav.make_torchrl_env` (many worlds per call); a
``TensorDictReplayBuffer`` over ``LazyTensorStorage(50_000)``; ``DQNLoss`` with
gamma 0.95; ``HardUpdate`` of the target network every 500 updates; Adam at
1e-3 on mini-batches of 64; a TorchRL logger (CSV, or TensorBoard when asked).

Command line: ``mjnav train --agent dqn``.

The names below are imported on first use, as ``mjnav.make_env`` is: importing a
submodule runs this file first, and ``mjnav train --help`` reads :mod:`.config`
(light) without loading torch, torchrl or the simulator that the others need.
"""

import importlib

_LAZY = {"CHECKPOINT_FORMAT": "checkpoint", "load_checkpoint": "checkpoint", "DQNConfig": "config",
         "config_field_docs": "config", "epsilon_after": "config", "moving_average": "curves",
         "plot_curve": "curves", "read_scalar_log": "logs", "train": "loop"}
"""Public name -> the submodule that defines it."""

__all__ = ["CHECKPOINT_FORMAT", "DQNConfig", "config_field_docs", "epsilon_after", "load_checkpoint",
           "moving_average", "plot_curve", "read_scalar_log", "train"]


def __getattr__(name):
    if name in _LAZY:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value  # once: later lookups do not come here
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
