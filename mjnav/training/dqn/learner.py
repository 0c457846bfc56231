"""The DQN learner: one gradient update per call of TorchRL's ``DQNLoss``, Adam and
``HardUpdate``, as lean as the framework allows.

Three things make an update cheap without changing its maths:

* mini-batches are drawn straight from the replay buffer's ``LazyTensorStorage``
  (uniform indices with replacement from torch's generator, as TorchRL's
  ``RandomSampler`` draws them), skipping the buffer's sampler, writer and
  transform bookkeeping;
* the loss (``DQNLoss`` forward: Q-values, the target network's bootstrap, the
  squared error) goes through ``torch.compile`` when ``DQNConfig.compile`` is set
  (TorchRL supports compiled losses; its sota DQN script has the same switch); the
  backward pass is compiled with it, and so is Adam's step;
* torch runs one intra-op thread (``torch.set_num_threads(1)``, set by the loop):
  on two cores the other one steps the worlds.
"""

from __future__ import annotations

import contextlib
import logging
import warnings

import torch
from tensordict import TensorDictBase
from torchrl.data import TensorDictReplayBuffer
from torchrl.objectives import DQNLoss, HardUpdate


@contextlib.contextmanager
def _no_internal_deprecations():
    """Compiling imports and traces torch and tensordict internals that emit
    deprecation notices about themselves (dm_control makes every DeprecationWarning
    visible); nothing a user can act on, so they are not shown."""
    dynamo_log = logging.getLogger("torch._dynamo")
    level = dynamo_log.level
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", FutureWarning)
        dynamo_log.setLevel(logging.ERROR)  # "Profiler record function ... will be ignored" in Adam's step
        try:
            yield
        finally:
            dynamo_log.setLevel(level)


class Learner:
    """Gradient updates of one DQN run."""

    def __init__(self, loss: DQNLoss, target_updater: HardUpdate, optimizer: torch.optim.Optimizer,
                 buffer: TensorDictReplayBuffer, batch_size: int, compile: bool):
        self.loss = loss
        self.target_updater = target_updater
        self.optimizer = optimizer
        self.buffer = buffer
        self.batch_size = batch_size
        self._warm = not compile  # True once the compiling first call is done
        if compile:
            with _no_internal_deprecations():
                self._loss_value = torch.compile(self._eager_loss_value)
                # PyTorch's compiled-optimizer recipe: the same Adam maths, fused into one kernel.
                self._optimizer_step = torch.compile(self.optimizer.step)
        else:
            self._loss_value = self._eager_loss_value
            self._optimizer_step = self.optimizer.step

    def _eager_loss_value(self, batch: TensorDictBase) -> torch.Tensor:
        return self.loss(batch)["loss"]

    def sample(self) -> TensorDictBase:
        """A mini-batch of ``batch_size`` transitions drawn uniformly with replacement."""
        storage = self.buffer.storage
        return storage[torch.randint(len(storage), (self.batch_size,))]

    def update(self) -> torch.Tensor:
        """One update on a fresh mini-batch; returns the loss (detached)."""
        if self._warm:
            return self._update()
        with _no_internal_deprecations():  # the first call compiles
            loss = self._update()
        self._warm = True
        return loss

    def _update(self) -> torch.Tensor:
        loss = self._loss_value(self.sample())
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self._optimizer_step()
        self.target_updater.step()
        return loss.detach()
