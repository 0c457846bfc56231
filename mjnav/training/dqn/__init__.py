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
"""

from mjnav.training.dqn.checkpoint import CHECKPOINT_FORMAT, load_checkpoint
from mjnav.training.dqn.config import DQNConfig, config_field_docs, epsilon_after
from mjnav.training.dqn.curves import moving_average, plot_curve
from mjnav.training.dqn.logs import read_scalar_log
from mjnav.training.dqn.loop import train

__all__ = ["CHECKPOINT_FORMAT", "DQNConfig", "config_field_docs", "epsilon_after", "load_checkpoint",
           "moving_average", "plot_curve", "read_scalar_log", "train"]
