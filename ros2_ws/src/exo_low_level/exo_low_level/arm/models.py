# SPDX-License-Identifier: Apache-2.0
"""The controller's own (nominal) models of the rehabilitation arms: kinematics and regressor.

The controller package may not import the plant package (docs/architecture.md), and a controller
on the real arm must carry its own model anyway. These satisfy :class:`controller.ArmModel`.
They are a second, independent implementation of the same robots as
``exo_plant_sim.arm.models``: here the inertia matrix is written as a basis ``M(q) = sum_k
theta_k M_k(q)`` and the Christoffel symbols come from a central difference of that basis, while
the plant differentiates analytically; the bringup tests check that both give the same
regressor.

Parameter vectors (same order as the plant's, so theta from one fits the other):
- :class:`NominalPlanarArm`, h = 3: ``M11 = th1 + 2 th2 c2, M12 = th3 + th2 c2, M22 = th3``
  (horizontal plane, no gravity);
- :class:`NominalRRRArm`, h = 8: ``theta = [I1+I2+I3, m2 lc^2 + m3 l^2, m3 l lc, m3 lc^2, I2+I3,
  I3, g (m2 lc + m3 l), g m3 lc]`` with joint 1 about x2 and joints 2-3 about the rotated x3.
"""

from __future__ import annotations

import math

import numpy as np

_FD_STEP_RAD = 1e-6


class _NominalArm:
    n_joints: int
    n_task: int
    n_params: int

    def mass_basis(self, q: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def gravity_basis(self, q: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def regressor(self, q: np.ndarray, dq: np.ndarray, dq_r: np.ndarray,
                  ddq_r: np.ndarray) -> np.ndarray:
        """``Y_d`` with ``Y_d theta = M ddq_r + C(q, dq) dq_r + g`` (eq. 3.3 term c)."""
        q = np.asarray(q, float)
        dq = np.asarray(dq, float)
        dq_r = np.asarray(dq_r, float)
        n = self.n_joints
        # dmb[k] = d(M basis)/dq_k, shape (n, h, n, n)
        dmb = np.stack([(self.mass_basis(q + _FD_STEP_RAD * e)
                         - self.mass_basis(q - _FD_STEP_RAD * e)) / (2.0 * _FD_STEP_RAD)
                        for e in np.eye(n)])
        # (C dq_r)_i = sum_jk 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k dq_r_j
        c_dqr = 0.5 * (np.einsum('khij,k,j->hi', dmb, dq, dq_r)
                       + np.einsum('jhik,k,j->hi', dmb, dq, dq_r)
                       - np.einsum('ihjk,k,j->hi', dmb, dq, dq_r))
        y = self.mass_basis(q) @ np.asarray(ddq_r, float) + c_dqr + self.gravity_basis(q)
        return y.T


class NominalPlanarArm(_NominalArm):
    """Planar 2-DOF arm; ``link_lengths_m`` default 0.35 m each (as the simulated testbed)."""

    n_joints = 2
    n_task = 2
    n_params = 3

    def __init__(self, link_lengths_m: tuple[float, float] = (0.35, 0.35)) -> None:
        if len(link_lengths_m) != 2 or not all(math.isfinite(v) and v > 0.0
                                               for v in link_lengths_m):
            raise ValueError(f'link_lengths_m must be two finite values > 0, got '
                             f'{link_lengths_m!r}')
        self.l1, self.l2 = (float(v) for v in link_lengths_m)

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        return np.array([self.l1 * math.cos(q[0]) + self.l2 * math.cos(q[0] + q[1]),
                         self.l1 * math.sin(q[0]) + self.l2 * math.sin(q[0] + q[1])])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        s1, c1 = math.sin(q[0]), math.cos(q[0])
        s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
        return np.array([[-self.l1 * s1 - self.l2 * s12, -self.l2 * s12],
                         [self.l1 * c1 + self.l2 * c12, self.l2 * c12]])

    def mass_basis(self, q: np.ndarray) -> np.ndarray:
        c2 = math.cos(q[1])
        return np.array([[[1.0, 0.0], [0.0, 0.0]],
                         [[2.0 * c2, c2], [c2, 0.0]],
                         [[0.0, 1.0], [1.0, 1.0]]])

    def gravity_basis(self, q: np.ndarray) -> np.ndarray:
        return np.zeros((3, 2))


class NominalRRRArm(_NominalArm):
    """3-DOF RRR arm of ch. 3.5.1 (link length 0.5 m)."""

    n_joints = 3
    n_task = 3
    n_params = 8

    def __init__(self, link_length_m: float = 0.5) -> None:
        if not (math.isfinite(link_length_m) and link_length_m > 0.0):
            raise ValueError(f'link_length_m must be finite and > 0, got {link_length_m!r}')
        self.l = float(link_length_m)

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        r = self.l * (math.cos(q[1]) + math.cos(q[1] + q[2]))
        return np.array([math.cos(q[0]) * r,
                         self.l * (1.0 + math.sin(q[1]) + math.sin(q[1] + q[2])),
                         -math.sin(q[0]) * r])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        c1, s1 = math.cos(q[0]), math.sin(q[0])
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        c23, s23 = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
        r = self.l * (c2 + c23)
        return np.array([[-s1 * r, -c1 * self.l * (s2 + s23), -c1 * self.l * s23],
                         [0.0, self.l * (c2 + c23), self.l * c23],
                         [-c1 * r, s1 * self.l * (s2 + s23), s1 * self.l * s23]])

    def mass_basis(self, q: np.ndarray) -> np.ndarray:
        c2, c3, c23 = math.cos(q[1]), math.cos(q[2]), math.cos(q[1] + q[2])
        mb = np.zeros((8, 3, 3))
        mb[0, 0, 0] = 1.0
        mb[1, 0, 0], mb[1, 1, 1] = c2 * c2, 1.0
        mb[2, 0, 0], mb[2, 1, 1] = 2.0 * c2 * c23, 2.0 * c3
        mb[2, 1, 2] = mb[2, 2, 1] = c3
        mb[3, 0, 0] = c23 * c23
        mb[3, 1, 1] = mb[3, 1, 2] = mb[3, 2, 1] = mb[3, 2, 2] = 1.0
        mb[4, 1, 1] = 1.0
        mb[5, 1, 2] = mb[5, 2, 1] = mb[5, 2, 2] = 1.0
        return mb

    def gravity_basis(self, q: np.ndarray) -> np.ndarray:
        c2, c23 = math.cos(q[1]), math.cos(q[1] + q[2])
        gb = np.zeros((8, 3))
        gb[6, 1] = c2
        gb[7, 1] = gb[7, 2] = c23
        return gb


NOMINAL_MODELS = {'planar': NominalPlanarArm, 'rrr': NominalRRRArm}
