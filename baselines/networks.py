"""A network over the neighbour slots that depends on neither their count nor their order.

``features="sets"`` policies read :func:`~baselines.features.set_features`: the agent's own and
its target's entries (the head), then one group of entries per neighbour slot. :class:`NeighbourSet`
encodes every slot with one shared network (``phi``), pools the encodings of the slots that hold a
neighbour by their mean and their maximum (Zaheer et al. 2017, "Deep Sets"; the masked pooling of
Qi et al. 2017's PointNet), and returns the head beside the pooled encodings and the fraction of
slots filled. Permuting the slots leaves the output as it is, and so does adding empty slots: a
policy trained where 2 of 4 slots are ever filled runs where all 4 are.

The slots' link bits, the first entry of each group, say which slots hold a neighbour. They reach
the network unnormalised (:func:`~baselines.normalisation.pool_slot_statistics` keeps them so),
so a slot is filled where its bit exceeds one half.
"""

from __future__ import annotations

import torch
from torch import nn


class NeighbourSet(nn.Module):
    """``(..., head + slots * width) -> (..., head + 2 hidden + 1)``: the head, the masked mean and
    maximum of ``phi`` over the filled slots (zeros where none is), and the filled fraction."""

    def __init__(self, head: int, slots: int, width: int, hidden: int = 64) -> None:
        super().__init__()
        self.head, self.slots, self.width, self.hidden = head, slots, width, hidden
        self.phi = nn.Sequential(nn.Linear(width, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh())

    @property
    def output_size(self) -> int:
        return self.head + 2 * self.hidden + 1

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        head = x[..., : self.head]
        groups = x[..., self.head :].reshape(x.shape[:-1] + (self.slots, self.width))
        filled = (groups[..., 0] > 0.5).to(x.dtype).unsqueeze(-1)  # (..., K, 1)
        encoded = self.phi(groups)
        count = filled.sum(dim=-2)
        mean = (encoded * filled).sum(dim=-2) / count.clamp(min=1.0)
        lowest = torch.finfo(x.dtype).min
        maximum = torch.where(filled > 0, encoded, torch.full_like(encoded, lowest)).amax(dim=-2)
        maximum = torch.where(count > 0, maximum, torch.zeros_like(maximum))
        return torch.cat((head, mean, maximum, count / self.slots), dim=-1)
