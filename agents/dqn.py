"""The paper's DQN policy: a TorchRL ``MLP`` 12-128-64-32-4 with ReLU inside a
greedy ``QValueActor`` (paper Table 1), and the shipped weights that fill it.

Only the policy side lives here; training (collector, replay buffer, loss,
checkpoints, validation, logs) is :mod:`mjnav.training.dqn`
(``mjnav train --agent dqn``).

A weights file (``WEIGHTS_FORMAT``) is a ``torch.save`` dict with ``format``,
``hidden`` (the hidden layer sizes), ``q_network`` (the MLP's state dict) and
optionally ``frame_stack`` (k > 1: the network reads the last k states
concatenated, oldest first, as TorchRL's ``CatFrames`` builds them in training);
``agents/weights/dqn.json`` records which file serves which tier, and the
command, seed and machine that trained it.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.data import Categorical
from torchrl.modules import MLP, QValueActor

from mjnav.errors import MjnavError
from mjnav.sim.tiers import resolve_tier
from mjnav.tasks.spaces import N_ACTIONS, STATE_SIZE

WEIGHTS_FORMAT = "mjnav-dqn-weights-v1"
"""``format`` of a policy-weights file (shipped weights and a run's ``best.pt``)."""
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
"""Where the shipped weights live."""
WEIGHTS_MANIFEST = WEIGHTS_DIR / "dqn.json"
"""Provenance and tier map of the shipped weights for the v1 tiers."""


def weights_manifest(version: str) -> Path:
    """The manifest of the weights shipped for one tier version: ``dqn.json`` for v1,
    ``dqn_<version>.json`` for later versions."""
    return WEIGHTS_MANIFEST if version == "v1" else WEIGHTS_DIR / f"dqn_{version}.json"
"""Which weights file serves which tier, and how it was trained."""


def make_q_network(hidden=(128, 64, 32), frame_stack: int = 1) -> nn.Module:
    """The Q-network: TorchRL ``MLP`` 12k -> hidden -> 4 with ReLU (paper Table 1: k = 1, 128-64-32)."""
    return MLP(in_features=STATE_SIZE * frame_stack, out_features=N_ACTIONS, num_cells=list(hidden),
               activation_class=nn.ReLU)


def make_actor(q_network: nn.Module) -> QValueActor:
    """Greedy ``QValueActor`` reading ``observation`` and writing an integer ``action``."""
    return QValueActor(q_network, in_keys=["observation"], spec=Categorical(N_ACTIONS, dtype=torch.int64))


class FrameStackPolicy(TensorDictModuleBase):
    """A greedy actor over the last ``k`` states, for episodes run one step at a time.

    Training stacks states with TorchRL's ``CatFrames(N=k, dim=-1)`` on the env; an
    agent in :func:`mjnav.eval.rollout.run_episode` sees one state per call, so this
    keeps the same window: oldest first, and at the start of an episode the first
    state repeated k times (``CatFrames``' ``padding="same"``). A test checks both
    give the same stacked observations.
    """

    in_keys = ["observation"]
    out_keys = ["action"]

    def __init__(self, actor: QValueActor, k: int):
        super().__init__()
        self.actor, self.k = actor, k
        self._window = None

    def reset_episode(self, info: dict) -> None:
        """A new episode: forget the previous one's states."""
        self._window = None

    def forward(self, tensordict):
        """Push ``observation`` into the window and act on the stacked window."""
        state = tensordict["observation"]
        if self._window is None or self._window.shape[:-1] != state.shape[:-1]:
            if self._window is not None:
                raise MjnavError(f"FrameStackPolicy got observations of batch shape {tuple(state.shape[:-1])} "
                                 f"after {tuple(self._window.shape[:-1])}; call reset_episode between episodes")
            self._window = state.repeat(*([1] * (state.ndim - 1)), self.k)
        else:
            self._window = torch.cat([self._window[..., state.shape[-1]:], state], dim=-1)
        tensordict.set("observation", self._window)
        tensordict = self.actor(tensordict)
        tensordict.set("observation", state)
        return tensordict


def with_frame_stack(actor: QValueActor, frame_stack: int):
    """``actor`` as run_episode drives it: itself, or a :class:`FrameStackPolicy` over it."""
    return actor if frame_stack == 1 else FrameStackPolicy(actor, frame_stack)


def make_policy(q_network: nn.Module, frame_stack: int = 1):
    """The greedy policy of ``q_network`` for run_episode, in eval mode."""
    return with_frame_stack(make_actor(q_network), frame_stack).eval()


def q_network_of(actor) -> nn.Module:
    """The Q-network inside an actor built by :func:`make_actor` or a :class:`FrameStackPolicy`
    (what a weights file stores)."""
    if isinstance(actor, FrameStackPolicy):
        actor = actor.actor
    # QValueActor = SafeSequential(TensorDictModule(q_network), QValueModule)
    return actor.module[0].module


def policy_from_weights(path: "str | Path"):
    """The greedy policy of a weights file (a ``QValueActor``, or a :class:`FrameStackPolicy`
    over one); MjnavError when missing or corrupt."""
    path = Path(path)
    if not path.is_file():
        raise MjnavError(f"DQN weights not found at {path}")
    try:
        # weights_only: a weights file is tensors and plain containers, never code.
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated zip, bad pickle, not a torch file at all
        raise MjnavError(f"DQN weights {path} are truncated or corrupt ({type(e).__name__})") from None
    if not isinstance(data, dict) or data.get("format") != WEIGHTS_FORMAT:
        raise MjnavError(f"{path} is not a {WEIGHTS_FORMAT} file")
    try:
        frame_stack = int(data.get("frame_stack", 1))
        q_network = make_q_network(tuple(data["hidden"]), frame_stack)
        q_network.load_state_dict(data["q_network"])
    except (KeyError, RuntimeError, TypeError, ValueError) as e:
        raise MjnavError(f"DQN weights {path} do not match the network ({type(e).__name__}: {e})") from None
    if frame_stack < 1:
        raise MjnavError(f"DQN weights {path} have frame_stack {frame_stack}, not >= 1")
    return make_policy(q_network, frame_stack)


def load_policy(tier: str) -> QValueActor:
    """The shipped DQN policy for ``tier``: a TorchRL module mapping a TensorDict
    with ``observation`` to one with ``action`` (greedy).

    Which weights serve which tier is recorded per tier version in
    ``agents/weights/dqn.json`` (v1) and ``dqn_<version>.json`` (later versions, see
    :func:`weights_manifest`). Raises MjnavError for an unknown tier or missing/corrupt
    weights.
    """
    spec = resolve_tier(tier)
    path = weights_manifest(spec.version)
    if not path.is_file():
        raise MjnavError(f"no shipped DQN weights for {spec.id}: {path} is missing")
    try:
        manifest = json.loads(path.read_text())
        name = manifest["tiers"][spec.name]
    except (ValueError, KeyError, TypeError):
        raise MjnavError(f"{path} lists no DQN weights for tier {spec.name!r}") from None
    return policy_from_weights(WEIGHTS_DIR / name)


__all__ = ["WEIGHTS_DIR", "WEIGHTS_FORMAT", "WEIGHTS_MANIFEST", "weights_manifest", "FrameStackPolicy", "load_policy",
           "make_actor", "make_policy", "make_q_network", "policy_from_weights", "q_network_of", "with_frame_stack"]
