"""The DQN learner: one gradient update per call of TorchRL's ``DQNLoss``, Adam and
the target updater (``HardUpdate`` or ``SoftUpdate``), as lean as the framework allows.

An update is: a mini-batch, the loss (``DQNLoss``: Double DQN or not, squared or
Huber error, importance weights under prioritised replay), the backward pass, an
optional clip of the gradient's global norm (``torch.nn.utils.clip_grad_norm_``),
Adam's step, the target update and, under prioritised replay, the new priorities
(the loss's ``td_error``) written back to the buffer's sampler.

Three things make an update cheap without changing its maths:

* uniform mini-batches are drawn straight from the replay buffer's ``LazyTensorStorage``
  (uniform indices with replacement from torch's generator, as TorchRL's
  ``RandomSampler`` draws them), skipping the buffer's sampler, writer and
  transform bookkeeping (prioritised replay goes through the buffer: its sampler
  keeps the sum tree);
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
from torchrl.objectives import DQNLoss
from torchrl.objectives.utils import TargetNetUpdater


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

    def __init__(self, loss: DQNLoss, target_updater: TargetNetUpdater, optimizer: torch.optim.Optimizer,
                 buffer: TensorDictReplayBuffer, batch_size: int, compile: bool, grad_clip: float = 0.0,
                 prioritized: bool = False):
        self.loss = loss
        self.target_updater = target_updater
        self.optimizer = optimizer
        self.buffer = buffer
        self.batch_size = batch_size
        self.grad_clip = grad_clip
        """Largest global gradient norm (0: no clipping)."""
        self.prioritized = prioritized
        """Sample through the buffer's prioritised sampler and update its priorities."""
        self._parameters = [p for group in optimizer.param_groups for p in group["params"]]
        self._warm = not compile  # True once the compiling first call is done
        if compile:
            with _no_internal_deprecations():
                self._loss_value = torch.compile(self._eager_loss_value)
                # PyTorch's compiled-optimizer recipe: the same Adam maths, fused into one kernel.
                self._optimizer_step = torch.compile(self.optimizer.step)
        else:
            self._loss_value = self._eager_loss_value
            self._optimizer_step = self.optimizer.step

    def _eager_loss_value(self, batch: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        loss = self.loss(batch)["loss"]
        # DQNLoss writes each sample's squared TD error into the batch (the priority
        # key); returned, so that a compiled call hands it back too.
        return loss, batch.get(self.loss.tensor_keys.priority)

    def sample(self) -> TensorDictBase:
        """A mini-batch of ``batch_size`` transitions: uniform with replacement, or
        from the prioritised sampler (with ``index`` and ``priority_weight``)."""
        if self.prioritized:
            return self.buffer.sample(self.batch_size)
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
        batch = self.sample()
        loss, td_error = self._loss_value(batch)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self._parameters, self.grad_clip)
        self._optimizer_step()
        self.target_updater.step()
        if self.prioritized:
            batch.set(self.loss.tensor_keys.priority, td_error)
            self.buffer.update_tensordict_priority(batch)
        return loss.detach()
