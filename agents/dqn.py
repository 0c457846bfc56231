"""The paper's DQN policy: a TorchRL ``MLP`` 12-128-64-32-4 with ReLU inside a
greedy ``QValueActor`` (paper Table 1), and the shipped weights that fill it.

Only the policy side lives here; training (collector, replay buffer, loss,
checkpoints, validation, logs) is :mod:`mjnav.training.dqn`
(``mjnav train --agent dqn``).

A weights file (``WEIGHTS_FORMAT``) is a ``torch.save`` dict with ``format``,
``hidden`` (the hidden layer sizes), ``q_network`` (the MLP's state dict) and
optionally ``frame_stack`` (k > 1: the network reads the last k inputs
concatenated, oldest first, as TorchRL's ``CatFrames`` builds them in training),
``observations`` (the optional blocks the network reads after the 12-value state,
concatenated in that order by TorchRL's ``CatTensors`` into ``dqn_input``; none in
the paper's agent; ``action_mask`` among them is not concatenated but masks the
greedy argmax, see :func:`make_actor`) and ``dueling`` (a dueling head, Wang et al. 2016);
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
from torchrl.envs import CatTensors
from torchrl.modules import MLP, QValueActor

from mjnav.agents.names import DQN_ROWS  # noqa: F401  (defined there, light, for the CLI's parsers)
from mjnav.errors import MjnavError
from mjnav.sim.tiers import get_tier, resolve_tier
from mjnav.tasks.perception import ACTION_MASK, Perception, check_perception, network_blocks
from mjnav.tasks.spaces import N_ACTIONS, STATE_SIZE

DQN_INPUT_KEY = "dqn_input"
"""The key the network reads when it observes more than the 12-value state."""

WEIGHTS_FORMAT = "mjnav-dqn-weights-v1"
"""``format`` of a policy-weights file (shipped weights and a run's ``best.pt``)."""
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
"""Where the shipped weights live."""
WEIGHTS_MANIFEST = WEIGHTS_DIR / "dqn.json"
"""Provenance and tier map of the shipped weights for the v1 tiers."""


def weights_manifest(version: str, row: str = "dqn") -> Path:
    """The manifest of the weights shipped for one tier version and bench row:
    ``dqn.json`` / ``dqn_paper.json`` for v1, ``dqn_<version>.json`` /
    ``dqn_paper_<version>.json`` for later versions."""
    if row not in DQN_ROWS:
        raise MjnavError(f"unknown DQN row {row!r}; valid: {', '.join(DQN_ROWS)}")
    stem = row.replace("-", "_")
    return WEIGHTS_DIR / (f"{stem}.json" if version == "v1" else f"{stem}_{version}.json")
"""Which weights file serves which tier, and how it was trained."""


def input_size(observations=()) -> int:
    """Entries of one network input: the 12-value state plus the declared blocks."""
    shapes = Perception(get_tier("medium"), network_blocks(observations)).shapes
    return STATE_SIZE + sum(int(shape[0]) for shape in shapes.values())


def input_key(observations=()) -> str:
    """``observation`` for the paper's state alone, else :data:`DQN_INPUT_KEY`."""
    return DQN_INPUT_KEY if network_blocks(observations) else "observation"


def make_input_transform(observations=()) -> "CatTensors | None":
    """TorchRL ``CatTensors`` that writes ``dqn_input``: the state, then each declared
    block in canonical order but ``action_mask`` (None when the network reads the state alone)."""
    blocks = network_blocks(observations)
    if not blocks:
        return None
    return CatTensors(in_keys=["observation", *blocks], out_key=DQN_INPUT_KEY, del_keys=False, sort=False)


class DuelingQNetwork(nn.Module):
    """Dueling head (Wang et al. 2016) on a TorchRL ``MLP`` trunk: Q = V + A - mean(A)."""

    def __init__(self, in_features: int, hidden=(128, 64, 32)):
        super().__init__()
        *trunk, last = hidden
        self.trunk = MLP(in_features=in_features, out_features=last, num_cells=list(trunk),
                         activation_class=nn.ReLU, activate_last_layer=True)
        self.value = MLP(in_features=last, out_features=1, num_cells=[])
        self.advantage = MLP(in_features=last, out_features=N_ACTIONS, num_cells=[])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Q-values (..., 4)."""
        h = self.trunk(x)
        advantage = self.advantage(h)
        return self.value(h) + advantage - advantage.mean(dim=-1, keepdim=True)


def make_q_network(hidden=(128, 64, 32), frame_stack: int = 1, observations=(), dueling: bool = False) -> nn.Module:
    """The Q-network: TorchRL ``MLP`` (12 + blocks) k -> hidden -> 4 with ReLU (paper
    Table 1: the state alone, k = 1, 128-64-32), or a :class:`DuelingQNetwork`."""
    in_features = input_size(observations) * frame_stack
    if dueling:
        return DuelingQNetwork(in_features, hidden)
    return MLP(in_features=in_features, out_features=N_ACTIONS, num_cells=list(hidden), activation_class=nn.ReLU)


def action_mask_key(observations=()) -> "str | None":
    """``action_mask`` when the agent declares that block (its actions are masked), else None."""
    return ACTION_MASK if ACTION_MASK in check_perception(observations) else None


def make_actor(q_network: nn.Module, observations=()) -> QValueActor:
    """Greedy ``QValueActor`` reading ``observation`` (or ``dqn_input``, the state and the
    declared blocks) and writing an integer ``action``; with ``action_mask`` declared, the
    argmax (and the ``chosen_action_value`` a bootstrap target reads) runs over the
    allowed actions only (TorchRL's ``action_mask_key``)."""
    return QValueActor(q_network, in_keys=[input_key(observations)], spec=Categorical(N_ACTIONS, dtype=torch.int64),
                       action_mask_key=action_mask_key(observations))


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

    def __init__(self, actor: QValueActor, k: int, key: str = "observation"):
        super().__init__()
        self.actor, self.k, self.key = actor, k, key
        self._window = None

    def reset_episode(self, info: dict) -> None:
        """A new episode: forget the previous one's states."""
        self._window = None

    def forward(self, tensordict):
        """Push the input (``observation`` or ``dqn_input``) into the window and act on the stacked window."""
        state = tensordict[self.key]
        if self._window is None or self._window.shape[:-1] != state.shape[:-1]:
            if self._window is not None:
                raise MjnavError(f"FrameStackPolicy got observations of batch shape {tuple(state.shape[:-1])} "
                                 f"after {tuple(self._window.shape[:-1])}; call reset_episode between episodes")
            self._window = state.repeat(*([1] * (state.ndim - 1)), self.k)
        else:
            self._window = torch.cat([self._window[..., state.shape[-1]:], state], dim=-1)
        tensordict.set(self.key, self._window)
        tensordict = self.actor(tensordict)
        tensordict.set(self.key, state)
        return tensordict


class DeclaredObservationPolicy(TensorDictModuleBase):
    """A DQN policy that reads optional observation blocks: declares them
    (``observations``, so the bench builds its env with them), concatenates them after
    the state with the same ``CatTensors`` as training, then acts."""

    in_keys = ["observation"]
    out_keys = ["action"]

    def __init__(self, inner, observations):
        super().__init__()
        self.inner = inner
        self.observations = check_perception(observations)
        self.in_keys = ["observation", *self.observations]
        self.concat = make_input_transform(self.observations)

    def reset_episode(self, info: dict) -> None:
        """A new episode: the inner frame stack (if any) forgets the last one."""
        if hasattr(self.inner, "reset_episode"):
            self.inner.reset_episode(info)

    def forward(self, tensordict):
        """Concatenate the declared blocks into ``dqn_input`` and act."""
        if ACTION_MASK in self.observations:
            mask = tensordict.get(ACTION_MASK)
            if mask.dtype != torch.bool:  # a float 0/1 block (Gymnasium, a hand-built TensorDict)
                tensordict.set(ACTION_MASK, mask > 0.5)
        return self.inner(tensordict if self.concat is None else self.concat(tensordict))


def with_frame_stack(actor: QValueActor, frame_stack: int, observations=()):
    """``actor`` as run_episode drives it: itself, or a :class:`FrameStackPolicy` over it,
    inside a :class:`DeclaredObservationPolicy` when it reads optional blocks."""
    key = input_key(observations)
    policy = actor if frame_stack == 1 else FrameStackPolicy(actor, frame_stack, key)
    return DeclaredObservationPolicy(policy, observations) if check_perception(observations) else policy


def make_policy(q_network: nn.Module, frame_stack: int = 1, observations=()):
    """The greedy policy of ``q_network`` for run_episode, in eval mode."""
    return with_frame_stack(make_actor(q_network, observations), frame_stack, observations).eval()


def q_network_of(actor) -> nn.Module:
    """The Q-network inside an actor built by :func:`make_actor`, a :class:`FrameStackPolicy`
    or a :class:`DeclaredObservationPolicy` (what a weights file stores)."""
    if isinstance(actor, DeclaredObservationPolicy):
        actor = actor.inner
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
        if frame_stack < 1:
            raise ValueError(f"frame_stack {frame_stack}, not >= 1")
        observations = check_perception(list(data.get("observations", ())))
        q_network = make_q_network(tuple(data["hidden"]), frame_stack, observations, bool(data.get("dueling", False)))
        q_network.load_state_dict(data["q_network"])
    except (KeyError, RuntimeError, TypeError, ValueError, MjnavError) as e:
        raise MjnavError(f"DQN weights {path} do not match the network ({type(e).__name__}: {e})") from None
    return make_policy(q_network, frame_stack, observations)


def load_policy(tier: str, row: str = "dqn") -> QValueActor:
    """The shipped DQN policy of bench row ``row`` (:data:`DQN_ROWS`) for ``tier``: a
    TorchRL module mapping a TensorDict with ``observation`` (and the blocks it
    declares) to one with ``action`` (greedy).

    Which weights serve which tier is recorded per tier version in
    ``agents/weights/dqn.json`` (v1) and ``dqn_<version>.json`` (later versions, see
    :func:`weights_manifest`). Raises MjnavError for an unknown tier or missing/corrupt
    weights.
    """
    spec = resolve_tier(tier)
    path = weights_manifest(spec.version, row)
    if not path.is_file():
        raise MjnavError(f"no shipped {row} weights for {spec.id}: {path} is missing")
    try:
        manifest = json.loads(path.read_text())
        name = manifest["tiers"][spec.name]
    except (ValueError, KeyError, TypeError):
        raise MjnavError(f"{path} lists no DQN weights for tier {spec.name!r}") from None
    return policy_from_weights(WEIGHTS_DIR / name)


__all__ = ["DQN_INPUT_KEY", "action_mask_key", "DQN_ROWS", "WEIGHTS_DIR", "WEIGHTS_FORMAT", "WEIGHTS_MANIFEST", "weights_manifest",
           "DeclaredObservationPolicy", "DuelingQNetwork", "FrameStackPolicy", "input_key", "input_size", "load_policy",
           "make_actor", "make_input_transform", "make_policy", "make_q_network", "policy_from_weights", "q_network_of",
           "with_frame_stack"]
