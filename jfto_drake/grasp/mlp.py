"""The classifier f: a SiLU MLP, evaluated in torch (training, autograd) or numpy (fast path).

The numpy path is hand-written forward and input-backward for the optimizer: eager torch
costs 3-5 us per operation (``docs/decisions.md``), so one pose through torch autograd is
dominated by overhead, while numpy needs ~20 array calls for value and gradient.
"""
from __future__ import annotations

import numpy as np


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))


def mlp_forward_backward(
    H0: np.ndarray, weights: list[tuple[np.ndarray, np.ndarray]], want_grad: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Logits (N,) of the MLP on features H0 (N, e) and d logit / d H0 (N, e).

    ``weights``: [(W (out, in), b (out,)), ...]; SiLU between layers, last layer linear
    with one output. sigma(z) = (1 + tanh(z / 2)) / 2, SiLU(z) = z sigma(z), SiLU'(z) =
    sigma(z) (1 + z (1 - sigma(z))). The element-wise passes run in place (at 1024 poses
    and 128 units they cost about as much as the matrix products), in the same order of
    operations as the plain expressions, so the results are the same to the last bit.
    """
    ds, h = [], H0
    for W, b in weights[:-1]:
        z = h @ W.T
        z += b
        s = np.multiply(z, 0.5)
        np.tanh(s, out=s)
        s += 1.0
        s *= 0.5                                    # sigma(z)
        h = z * s                                   # SiLU(z)
        if want_grad:
            d = np.subtract(1.0, s)
            d *= z
            d += 1.0
            d *= s                                  # SiLU'(z)
            ds.append(d)
    W, b = weights[-1]
    logit = (h @ W.T + b)[:, 0]
    if not want_grad:
        return logit, None
    g = W                                           # (1, units): d logit / d h of the last hidden layer
    for (W, _), d in zip(reversed(weights[:-1]), reversed(ds)):
        d *= g
        g = d @ W
    return logit, g


def make_torch_mlp(dim_in: int, hidden: tuple[int, ...]):
    """torch.nn.Sequential of Linear + SiLU layers with one output logit."""
    import torch

    layers, d = [], dim_in
    for h in hidden:
        layers += [torch.nn.Linear(d, h), torch.nn.SiLU()]
        d = h
    layers.append(torch.nn.Linear(d, 1))
    return torch.nn.Sequential(*layers)


def torch_mlp_weights(net) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(W, b)] float64 numpy copies of the Linear layers of ``net``."""
    import torch

    return [
        (m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy())
        for m in net
        if isinstance(m, torch.nn.Linear)
    ]
