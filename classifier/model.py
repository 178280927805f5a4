"""The 1D-CNN of the paper's Table 4 (Wang et al. 2025, §4.2).

    layer     kernel  stride  channels  output (2000-point input)
    input        -       -        -      2000 x 1
    conv1        3       1        4      2000 x 4      ('same' padding, ReLU)
    maxpool1     2       2        -      1000 x 4
    conv2        3       1        8      1000 x 8      ('same' padding, ReLU)
    maxpool2     2       2        -       500 x 8
    flatten      -       -        -      4000
    dense        -       -       32      32            (ReLU, dropout 0.1)
    output       -       -   classes     n_classes     (logits; softmax is in the loss)

Any input length works: the dense layer's width is 8 * floor(floor(L / 2) / 2). For L = 2000 and
five classes the network has 16 + 104 + 128,032 + 165 = 128,317 parameters.

The paper's "SoftMax" row is applied by `torch.nn.CrossEntropyLoss` (log-softmax + NLL) during
training and by `predict_proba` at inference, so `forward` returns logits.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class Table4Config:
    """Hyperparameters of the Table 4 network (what a saved model's config.json records)."""

    input_length: int = 2000
    n_classes: int = 5
    conv1_channels: int = 4
    conv2_channels: int = 8
    kernel_size: int = 3
    pool_size: int = 2
    dense_units: int = 32
    dropout: float = 0.1

    def __post_init__(self) -> None:
        min_len = self.pool_size**2
        if int(self.input_length) < min_len:
            raise ValueError(f"input_length must be >= {min_len} samples, got {self.input_length}")
        if int(self.n_classes) < 2:
            raise ValueError(f"n_classes must be >= 2, got {self.n_classes}")
        if not 0.0 <= float(self.dropout) < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")

    @property
    def flatten_size(self) -> int:
        """Width of the flattened feature map: 8 * floor(floor(L/2)/2) (4000 for L = 2000)."""
        return self.conv2_channels * ((self.input_length // self.pool_size) // self.pool_size)

    def to_dict(self) -> dict:
        return {"name": "Table4CNN", **asdict(self)}

    @classmethod
    def from_dict(cls, d: dict) -> "Table4Config":
        d = {k: v for k, v in d.items() if k != "name"}
        return cls(**d)


class Table4CNN(nn.Module):
    """The paper's Table 4 network. Input (batch, length) or (batch, 1, length); output logits."""

    def __init__(self, config: Table4Config | None = None, **kwargs) -> None:
        super().__init__()
        c = config if config is not None else Table4Config(**kwargs)
        self.config = c
        self.conv1 = nn.Conv1d(1, c.conv1_channels, c.kernel_size, stride=1, padding="same")
        self.pool1 = nn.MaxPool1d(c.pool_size)
        self.conv2 = nn.Conv1d(c.conv1_channels, c.conv2_channels, c.kernel_size, stride=1, padding="same")
        self.pool2 = nn.MaxPool1d(c.pool_size)
        self.flatten = nn.Flatten()
        self.dense = nn.Linear(c.flatten_size, c.dense_units)
        self.dropout = nn.Dropout(c.dropout)
        self.output = nn.Linear(c.dense_units, c.n_classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 2:                        # (batch, length) -> (batch, 1, length)
            x = x.unsqueeze(1)
        x = self.pool1(torch.relu(self.conv1(x)))     # conv1 k3 4 ch, ReLU, max-pool 2
        x = self.pool2(torch.relu(self.conv2(x)))     # conv2 k3 8 ch, ReLU, max-pool 2
        x = self.flatten(x)                           # 4000 for a 2000-point input
        x = self.dropout(torch.relu(self.dense(x)))   # dense 32, ReLU, dropout 0.1
        return self.output(x)                         # one logit per class (softmax in the loss)

    def kernels(self) -> list[torch.Tensor]:
        """The weight matrices/kernels the L2 penalty applies to (biases excluded)."""
        return [self.conv1.weight, self.conv2.weight, self.dense.weight, self.output.weight]


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
