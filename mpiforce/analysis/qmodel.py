"""The q-model on our lattice: the diffusive reference for ``G(x, z)``.

Coppersmith, Liu, Majumdar, Narayan and Witten (1996), "Model for force
fluctuations in bead packs", Phys. Rev. E 53, 4673.  Each grain passes a
fraction ``q`` of the load it carries to its lower-left neighbour and
``1 - q`` to its lower-right one, with ``q`` uniform in [0, 1], independent
from grain to grain.  For a point load at the top, the mean response at
depth ``z = i + 1`` is binomial, ``C(i, k) / 2^i`` at ``x = -i/2 + k``, as
long as it has not wrapped around the periodic packing (``i < M``); the
functions below follow the lattice exactly, wrap included.

Dependency rule: numpy only.
"""

from __future__ import annotations

import numpy as np

# Moments of q ~ U(0, 1): E[q] = 1/2, E[q^2] = E[(1-q)^2] = 1/3, E[q(1-q)] = 1/6.
_EQ, _EQ2, _EQ1Q = 0.5, 1.0 / 3.0, 1.0 / 6.0


def _transfer(M: int, q_left: float, q_right: float) -> np.ndarray:
    """``T[k, j]``: share of grain ``j``'s load that reaches grain ``k`` one layer down."""
    T = np.zeros((M, M))
    for j in range(M):
        T[(j - 1) % M, j] += q_left
        T[j, j] += q_right
    return T


def qmodel_response(layers: int, width: int):
    """Mean and grain-to-grain variance of the q-model's response to a unit point load.

    Parameters
    ----------
    layers, width : int
        ``L`` and ``M`` of the packing; the load sits on grain
        ``(0, (M - 1) / 2)``, as the overload does in docs/model.md.

    Returns
    -------
    mean, var : ndarray, shape (L, M)
        ``E[G]`` and ``Var[G]`` over realisations of the ``q``'s.
    """
    M = width
    j0 = (M - 1) // 2
    w = np.zeros(M)
    w[j0] = 1.0
    second = np.outer(w, w)  # E[w_a w_b]
    mean = np.zeros((layers, M))
    var = np.zeros((layers, M))
    T = _transfer(M, _EQ, 1 - _EQ)
    for i in range(layers):
        mean[i] = w
        var[i] = np.diag(second) - w**2
        # E[w'_k w'_l] = sum_{a != b} E[T_ka] E[T_lb] S_ab + sum_a E[T_ka T_la] S_aa
        new_second = T @ (second - np.diag(np.diag(second))) @ T.T
        for a in range(M):
            left, right = (a - 1) % M, a
            s = second[a, a]
            new_second[left, left] += _EQ2 * s
            new_second[right, right] += _EQ2 * s
            if left != right:
                new_second[left, right] += _EQ1Q * s
                new_second[right, left] += _EQ1Q * s
        w = T @ w
        second = new_second
    return mean, var


def qmodel_monte_carlo(layers: int, width: int, samples: int, rng) -> np.ndarray:
    """Direct simulation: ``samples`` independent q-model responses, shape (samples, L, M)."""
    M = width
    out = np.zeros((samples, layers, M))
    w = np.zeros((samples, M))
    w[:, (M - 1) // 2] = 1.0
    for i in range(layers):
        out[:, i] = w
        q = rng.random((samples, M))
        nxt = w * (1 - q)                       # to the lower-right, same j
        nxt += np.roll(w * q, -1, axis=1)       # to the lower-left, j - 1
        w = nxt
    return out
