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
                 prioritized: bool = False, demo_fraction: float = 0.25, margin: float = 0.8,
                 margin_weight: float = 1.0):
        self.loss = loss
        self.demos = None
        """Storage of demonstration transitions (DQfD), set by :meth:`set_demonstrations`."""
        self.demo_fraction, self.margin, self.margin_weight = demo_fraction, margin, margin_weight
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

    def set_demonstrations(self, storage) -> None:
        """Draw ``demo_fraction`` of every mini-batch from ``storage`` (demonstrations, DQfD)
        and add the large-margin loss on those samples."""
        self.demos = storage

    def _eager_loss_value(self, batch: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        loss = self.loss(batch)["loss"]
        if self.demos is not None:
            loss = loss + self.margin_weight * large_margin_loss(self.loss, batch, self.margin)
        # DQNLoss writes each sample's squared TD error into the batch (the priority
        # key); returned, so that a compiled call hands it back too.
        return loss, batch.get(self.loss.tensor_keys.priority)

    def sample(self, demos_only: bool = False) -> TensorDictBase:
        """A mini-batch of ``batch_size`` transitions: uniform with replacement, or
        from the prioritised sampler (with ``index`` and ``priority_weight``). With
        demonstrations, ``demo_fraction`` of it (all of it when ``demos_only``, as in
        DQfD's pre-training) comes from them, uniformly, marked by a ``demo`` flag."""
        if self.prioritized:
            return self.buffer.sample(self.batch_size)
        storage = self.buffer.storage
        if self.demos is None:
            return storage[torch.randint(len(storage), (self.batch_size,))]
        n_demo = self.batch_size if demos_only else max(1, int(round(self.demo_fraction * self.batch_size)))
        parts = []
        if n_demo < self.batch_size:
            parts.append(storage[torch.randint(len(storage), (self.batch_size - n_demo,))])
        parts.append(self.demos[torch.randint(len(self.demos), (n_demo,))])
        batch = torch.cat([part.exclude("index") for part in parts])  # the buffer's writer adds "index"
        batch.set("demo", torch.arange(self.batch_size) >= self.batch_size - n_demo)
        return batch

    def update(self, demos_only: bool = False) -> torch.Tensor:
        """One update on a fresh mini-batch (of demonstrations alone when ``demos_only``);
        returns the loss (detached)."""
        if self._warm:
            return self._update(demos_only)
        with _no_internal_deprecations():  # the first call compiles
            loss = self._update(demos_only)
        self._warm = True
        return loss

    def _update(self, demos_only: bool = False) -> torch.Tensor:
        batch = self.sample(demos_only)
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


def large_margin_loss(loss: DQNLoss, batch: TensorDictBase, margin: float) -> torch.Tensor:
    """DQfD's supervised loss (Hester et al. 2018, Eq. 2) averaged over the batch's
    ``demo`` samples: ``max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)`` with ``l = margin`` for
    every action but the demonstrated ``a_E`` (0 for it), from the online network.
    It is zero when the demonstrated action's value leads every other by the margin.
    With an action mask (the actor's ``action_mask_key``), the max runs over the
    allowed actions only, as the greedy policy's argmax does."""
    td = batch.select(*loss.value_network.in_keys).clone(False)
    with loss.value_network_params.to_module(loss.value_network, preserve_module_state=False):
        loss.value_network(td)
    q = td.get(loss.tensor_keys.action_value)
    mask_key = loss.value_network[-1].action_mask_key  # QValueActor = (Q-network, QValueModule)
    if mask_key is not None:
        q = torch.where(batch.get(mask_key), q, torch.finfo(q.dtype).min)
    action = batch.get(loss.tensor_keys.action).reshape(-1, 1)
    margins = torch.full_like(q, float(margin)).scatter(-1, action, 0.0)
    per_sample = (q + margins).max(dim=-1).values - q.gather(-1, action).squeeze(-1)
    demo = batch.get("demo").to(q.dtype)
    return (per_sample * demo).sum() / demo.sum().clamp(min=1.0)
