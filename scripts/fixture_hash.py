"""Deterministic stand-in weights for fixtures that hold a ResNet18 (45 MB, too much to commit):
each tensor's values come from an integer hash of (tensor number, element index) that the Rust
tests recompute exactly (`crates/policy/tests/common/mod.rs`, `backbone_value`)."""

import math

import torch


def unit(k: int, i: int) -> float:
    """A uniform value in [0, 1) from tensor number k and element i (a 32-bit integer hash)."""
    h = ((i + 1) * 2654435761 + (k + 1) * 40503) % 2**32
    h ^= h >> 16
    h = (h * 2246822519) % 2**32
    h ^= h >> 13
    return h / 2**32


def backbone_value(name: str, shape, k: int):
    n = math.prod(shape)
    u = torch.tensor([unit(k, i) for i in range(n)], dtype=torch.float64)
    if name.endswith("running_var"):
        v = 1.0 + 0.5 * u
    elif name.endswith("running_mean") or name.endswith("bias"):
        v = 0.1 * (2 * u - 1)
    elif len(shape) == 1:  # a norm's weight
        v = 1.0 + 0.2 * (2 * u - 1)
    else:  # convolution: uniform with kaiming's variance, 2 / fan_in
        fan_in = math.prod(shape[1:])
        v = math.sqrt(6.0 / fan_in) * (2 * u - 1)
    return v.to(torch.float32).reshape(shape)


def hash_backbone(module: torch.nn.Module) -> None:
    """Overwrites every tensor of `module`'s state dict, numbered in sorted-name order."""
    sd = module.state_dict()
    with torch.no_grad():
        for k, name in enumerate(sorted(sd)):
            sd[name].copy_(backbone_value(name, tuple(sd[name].shape), k))
