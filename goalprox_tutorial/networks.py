"""Networks of appendix F.2, shared by the policy, the proximity function and the discriminators.

Introduced in ``notebooks/02_offline_proximity.ipynb``.

NAVIGATION encoders (input: one-hot states (B, 19, 19, 4), read as channels-last NCHW):

- ``"spatial"`` (default): the authors' code — 2x2 convolutions with stride 1 and one 2x2 max-pool,
  ``CONV(2,1,16)-ReLU-MaxPool(2)-CONV(2,1,32)-ReLU-CONV(2,1,64)-ReLU`` -> 7x7x64 = 3136 features
  (19 -> 18 -> 9 (pool) -> 8 -> 7).
  It keeps the grid's spatial resolution, which NAVIGATION needs: a network that shrinks the grid
  to a few cells learns it much more slowly, even with a perfect reward (compare ``encoder="strided"``
  under ``--method bfs-oracle``).
- ``"strided"``: F.2 as written, ``CONV(3,2,16)-ReLU-MaxPool(2,2)-CONV(3,2,32)-ReLU-CONV(3,2,64)``.
  As written it does not fit a 19x19 input; with padding 1 on every convolution it gives
  19 -> 10 -> 5 (pool) -> 3 -> 2, i.e. 2x2x64 = 256 features.

Ensembles (the proximity function has 5 members) are evaluated in *one* forward pass: the first
convolution is shared input -> all members' channels, later convolutions are grouped by member,
and fully connected layers are batched matrix products over a leading member axis.
"""

from __future__ import annotations

from typing import Callable

import torch
from torch import nn

ENCODERS = ("spatial", "strided")
# one activation for every hidden layer, or one per hidden layer
Activation = type[nn.Module] | tuple[type[nn.Module], ...]


def _encoder_layers(kind: str, in_channels: int, members: int) -> list[nn.Module]:
    """Conv layers of encoder ``kind`` for ``members`` stacked networks (channels grouped by member)."""
    if kind == "spatial":
        conv = {"kernel_size": 2, "stride": 1, "padding": 0}
    elif kind == "strided":
        conv = {"kernel_size": 3, "stride": 2, "padding": 1}
    else:
        raise ValueError(f"unknown encoder {kind!r}; expected one of {ENCODERS}")
    m = members
    return [
        nn.Conv2d(in_channels, 16 * m, **conv),  # the input is shared, so no grouping needed here
        # Max-pool before ReLU: the same function (ReLU is monotone, so the two commute), but the
        # ReLU then runs on a 4x smaller tensor -- the largest activation of the network.
        nn.MaxPool2d(2),
        nn.ReLU(),
        nn.Conv2d(16 * m, 32 * m, groups=m, **conv),
        nn.ReLU(),
        nn.Conv2d(32 * m, 64 * m, groups=m, **conv),
        nn.ReLU(),
    ]


def action_planes(actions: torch.Tensor, num_actions: int, like: torch.Tensor) -> torch.Tensor:
    """One-hot ``actions`` (B,) shaped like ``like`` (B, ..., C) with ``num_actions`` channels:
    constant planes (B, H, W, A) for grid states, a vector (B, A) for vector states."""
    one_hot = torch.nn.functional.one_hot(actions.long(), num_actions).to(like.dtype)
    return one_hot.reshape(len(actions), *[1] * (like.dim() - 2), num_actions).expand(*like.shape[:-1], num_actions)


def with_actions(states: torch.Tensor, actions: torch.Tensor, valid: torch.Tensor, num_actions: int) -> torch.Tensor:
    """f(s, a)'s input for states (B, *state) and actions (B,) or (B, action_dim): grids get the
    one-hot action as constant planes on the channel axis, vectors the action appended; where
    ``valid`` (B,) is False (a final state: no action follows) the action part is all zeros."""
    if actions.is_floating_point():  # continuous, clipped as executed
        part = actions.float().clamp(-1.0, 1.0)
        return torch.cat([states.float(), part * valid[:, None]], dim=-1)
    part = action_planes(actions, num_actions, states)
    mask = valid.reshape(len(valid), *[1] * (states.dim() - 1)).to(part.dtype)
    return torch.cat([states, part * mask], dim=-1)


@torch.no_grad()
def in_chunks(
    fn: Callable[[torch.Tensor], torch.Tensor], inputs: torch.Tensor, chunk: int = 256, dim: int = 0
) -> torch.Tensor:
    """``fn`` over ``inputs`` (B, ...) in cache-sized chunks of ``chunk`` rows, the outputs
    concatenated along ``dim``: 0 for outputs (B, ...), -1 for (..., B) such as an ensemble's
    (M, B). Without gradients; every scorer of states in the package goes through here."""
    return torch.cat([fn(inputs[i : i + chunk]) for i in range(0, len(inputs), chunk)], dim=dim)


def grid_to_nchw(states: torch.Tensor) -> torch.Tensor:
    """(B, H, W, C) states -> float (B, C, H, W) in channels-last memory (a view, no copy).

    channels-last is the faster memory layout for convolutions on CPU.
    """
    return states.float().permute(0, 3, 1, 2)


class GridEncoder(nn.Module):
    """CNN encoder for ``members`` networks at once: (B, H, W, C) -> (members, B, features)."""

    def __init__(self, grid_shape: tuple[int, int, int], kind: str = "spatial", members: int = 1) -> None:
        super().__init__()
        self.members = members
        self.convs = nn.Sequential(*_encoder_layers(kind, grid_shape[-1], members))
        self.convs.to(memory_format=torch.channels_last)
        with torch.no_grad():
            out = self.convs(torch.zeros(1, grid_shape[2], grid_shape[0], grid_shape[1]))
        self.out_shape = out.shape[1:]  # (members * 64, h, w)
        self.features = out[0].numel() // members

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        h = self.convs(grid_to_nchw(states).contiguous(memory_format=torch.channels_last))
        batch, _, height, width = h.shape
        # (B, M*64, h, w) -> (M, B, 64*h*w): member-major, channels-last order inside a member
        h = h.reshape(batch, self.members, -1, height, width).permute(1, 0, 3, 4, 2)
        return h.reshape(self.members, batch, self.features)


class EnsembleLinear(nn.Module):
    """A linear layer per member: (M, B, in) -> (M, B, out), initialised like ``nn.Linear``."""

    def __init__(self, members: int, in_features: int, out_features: int) -> None:
        super().__init__()
        layers = [nn.Linear(in_features, out_features) for _ in range(members)]
        self.weight = nn.Parameter(torch.stack([layer.weight.T for layer in layers]).detach().clone())
        self.bias = nn.Parameter(torch.stack([layer.bias[None] for layer in layers]).detach().clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class EnsembleMLP(nn.Module):
    """``members`` MLPs evaluated together: (M, B, in) -> (M, B, out). ``activation``: one class
    for every hidden layer, or a tuple of one per hidden layer."""

    def __init__(
        self,
        members: int,
        in_features: int,
        hidden: tuple[int, ...],
        out_features: int,
        activation: Activation = nn.Tanh,
    ) -> None:
        super().__init__()
        sizes = (in_features, *hidden)
        activations = activation if isinstance(activation, tuple) else (activation,) * len(hidden)
        if len(activations) != len(hidden):
            raise ValueError(f"{len(activations)} activations for {len(hidden)} hidden layers")
        layers: list[nn.Module] = []
        for a, b, act in zip(sizes[:-1], sizes[1:], activations):
            layers += [EnsembleLinear(members, a, b), act()]
        layers.append(EnsembleLinear(members, sizes[-1], out_features))
        self.layers = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)


class EnsembleNetwork(nn.Module):
    """``members`` scalar-output networks on states: (B, *state_shape) -> (M, B).

    Grid states (3-d) go through a ``GridEncoder`` then a hidden layer; vector states through an
    MLP. Used by the proximity function (5 members) and the discriminators (1 member).
    """

    def __init__(
        self,
        state_shape: tuple[int, ...],
        members: int = 1,
        hidden: tuple[int, ...] = (64,),
        encoder: str = "spatial",
        activation: Activation = nn.ReLU,
    ) -> None:
        super().__init__()
        self.members = members
        if len(state_shape) == 3:
            self.encoder: nn.Module | None = GridEncoder(state_shape, encoder, members)
            in_features = self.encoder.features
        else:
            self.encoder = None
            in_features = state_shape[0]
        self.head = EnsembleMLP(members, in_features, hidden, 1, activation)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        if self.encoder is not None:
            h = self.encoder(states)
        else:
            h = states.float().expand(self.members, *states.shape)
        return self.head(h).squeeze(-1)
