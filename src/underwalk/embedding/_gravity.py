"""G1 = dV/dq1 and its first and second derivatives, in closed form.

For a planar chain pinned at the stance foot (conventions:
:mod:`underwalk.model.chain`) the potential energy is
``V = g sum_i b_i cos(phi_i)`` with ``phi_i = theta_1 + ... + theta_i`` and
``b_i = m_i c_i + l_i sum_{k > i} m_k`` (the link's own centre of mass plus
the links carried beyond it). Since every ``phi_i`` contains ``theta_1``::

    G1 = dV/dtheta_1 = -g sum_i b_i sin(phi_i) = -g M x_com
    dG1/dtheta_j = -g sum_{i >= j} b_i cos(phi_i)
    d2G1/dtheta_j dtheta_k = g sum_{i >= max(j, k)} b_i sin(phi_i)

so ``-G1 = g M x_com`` (thesis xi3 of (4.12)) and ``-dG1/dt = g M dx_com/dt``
(xi4). The results are returned in robot coordinates
(``q[k] = theta[order[k]]``). Tests compare ``G1`` with the model's
generated ``gravity_vector``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["GravityTerm"]


class GravityTerm:
    """Closed-form ``G1(q)``, its gradient and Hessian for a model's parameters.

    Parameters
    ----------
    model : Model
        Its first robot coordinate must be ``theta_1`` (the stance-foot angle).
    """

    def __init__(self, model):
        p = model.params
        n = p.n
        masses = np.array([lk.mass for lk in p.links])
        lengths = np.array([lk.length for lk in p.links])
        coms = np.array([lk.com for lk in p.links])
        beyond = np.array([masses[i + 1:].sum() for i in range(n)])
        self.b = masses * coms + lengths * beyond          # [kg m]
        self.g = float(p.gravity)
        self.mass = float(masses.sum())
        self.order = np.array(model.coords.order, dtype=np.int64)
        self.inverse = np.array(model.coords.inverse, dtype=np.int64)
        self.n = n
        # mask[j, i] = 1 if i >= j (phi_i depends on theta_j)
        self._upper = np.triu(np.ones((n, n)))

    def _phi(self, q):
        theta = np.asarray(q, dtype=float)[self.inverse]
        return np.cumsum(theta)

    def G1(self, q) -> float:
        """``G1 = dV/dq1 = -g M x_com`` [N m]."""
        return float(-self.g * self.b @ np.sin(self._phi(q)))

    def all(self, q):
        """``(G1, grad G1 (n,), Hessian of G1 (n, n))`` in robot coordinates."""
        phi = self._phi(q)
        bs = self.b * np.sin(phi)
        bc = self.b * np.cos(phi)
        G1 = -self.g * bs.sum()
        grad_th = -self.g * (self._upper @ bc)                 # sum over i >= j
        # H_jk = g sum_{i >= max(j,k)} b_i sin phi_i = g * tail[max(j,k)]
        tail = np.cumsum(bs[::-1])[::-1]
        jk = np.maximum.outer(np.arange(self.n), np.arange(self.n))
        H_th = self.g * tail[jk]
        o = self.order
        return float(G1), grad_th[o], H_th[np.ix_(o, o)]
