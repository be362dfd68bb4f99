"""The paper's actor and critic (section "Deep Network Architectures").

Actor mu(s): flatten(5 x 8 = 40) -> [Linear 256 -> BN -> ReLU] x 3 -> Linear 4 -> tanh.
Critic Q(s, a): state head  flatten(40) -> Linear 192 -> BN -> ReLU,
                action head a(4)        -> Linear 64  -> BN -> ReLU,
                concat(256) -> [Linear 256 -> BN -> ReLU] x 2 -> Linear 1.
"Each of the fully connected layers is followed by a Batch Normalization layer": every hidden layer;
not the outputs (a BN on Q or on the tanh input would pin their scale). Initialisation as DDPG
(Lillicrap et al. 2015): hidden layers PyTorch's default U(+-1/sqrt(fan_in)), output layers
U(+-3e-3) so the first actions and Q values are near zero.

BatchNorm modes are the caller's business (see ``agent.ddpg``): eval mode (running statistics) to act
and for targets, train mode while fitting.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

FINAL_INIT = 3e-3


def _block(n_in: int, n_out: int, batch_norm: bool) -> list[nn.Module]:
    layers: list[nn.Module] = [nn.Linear(n_in, n_out)]
    if batch_norm:
        layers.append(nn.BatchNorm1d(n_out))
    layers.append(nn.ReLU())
    return layers


def _small_init(layer: nn.Linear) -> nn.Linear:
    nn.init.uniform_(layer.weight, -FINAL_INIT, FINAL_INIT)
    nn.init.uniform_(layer.bias, -FINAL_INIT, FINAL_INIT)
    return layer


class Actor(nn.Module):
    def __init__(self, obs_dim: int, action_dim: int, hidden: Sequence[int] = (256, 256, 256), batch_norm: bool = True) -> None:
        super().__init__()
        layers: list[nn.Module] = [nn.Flatten()]
        n = obs_dim
        for h in hidden:
            layers += _block(n, h, batch_norm)
            n = h
        layers += [_small_init(nn.Linear(n, action_dim)), nn.Tanh()]
        self.net = nn.Sequential(*layers)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


class Critic(nn.Module):
    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        state_hidden: int = 192,
        action_hidden: int = 64,
        hidden: Sequence[int] = (256, 256),
        batch_norm: bool = True,
    ) -> None:
        super().__init__()
        self.state_head = nn.Sequential(nn.Flatten(), *_block(obs_dim, state_hidden, batch_norm))
        self.action_head = nn.Sequential(*_block(action_dim, action_hidden, batch_norm))
        layers: list[nn.Module] = []
        n = state_hidden + action_hidden
        for h in hidden:
            layers += _block(n, h, batch_norm)
            n = h
        layers.append(_small_init(nn.Linear(n, 1)))
        self.body = nn.Sequential(*layers)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q(s, a) with shape (B,)."""
        z = torch.cat([self.state_head(obs), self.action_head(action)], dim=-1)
        return self.body(z).squeeze(-1)
