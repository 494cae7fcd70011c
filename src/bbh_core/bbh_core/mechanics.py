"""Planar rigid-body dynamics of a kinematic tree in generalised coordinates.

The robot is a tree of rigid bodies in the sagittal plane (x forward, y up).
Body ``i`` hangs from its parent ``parent[i]`` (-1 = world) by one joint:

* revolute: child frame origin at ``origin[i]`` in the parent frame, child
  orientation = parent + ``angle0[i]`` + q_i;
* prismatic: child origin at ``origin[i] + axis[i]·q_i`` (parent frame),
  child orientation = parent + ``angle0[i]``.

A floating base is the chain world -x-> -y-> -pitch-> body of two massless
prismatic bodies and one revolute.  Any joint can be *locked* (``dof[i] = -1``),
its coordinate then held at ``q_lock[i]``; that is how the rigs of
:mod:`bbh_core.robots` constrain the base.

For the free coordinates q (shape (n,)) the kernels compute, per body, the
origin Jacobian J_o (2, n), the angle Jacobian J_w (n,) and the velocity-product
acceleration of the origin (the J̇q̇ term with q̈ = 0).  The joint-space mass
matrix is the composite sum

    M = Σ_i m_i J_ci^T J_ci + I_i J_wi J_wi^T,

and the bias (Coriolis, centrifugal, gravity) generalised force is

    h = Σ_i J_ci^T m_i (a_ci^bias - g),

so M q̈ + h = Σ_e J_e^T F_e for external point forces F_e.  In the plane all
angular velocities are parallel, so the gyroscopic term vanishes and the
angular bias acceleration is zero; the only velocity-product terms are the
centripetal -ω² r and, for a prismatic joint on a rotating parent, the
Coriolis term 2 ω × (axis q̇).  This is the composite-rigid-body result (CRBA
gives the same M; RNEA with q̈ = 0 the same h), written with Jacobians
because the trees here have at most a dozen bodies.
"""
from __future__ import annotations

import math

import numpy as np

from ._jit import njit_inline

REVOLUTE = 0
PRISMATIC = 1


@njit_inline
def tree_kinematics(parent, jtype, origin, angle0, axis, dof, q_lock, q, qd,
                    phi, org, omega, vorg, aorg, jo, jw) -> None:
    """Poses, velocities, bias accelerations and Jacobians of every body frame.

    Inputs: tree arrays of shape (n_b,) / (n_b, 2); ``q``, ``qd`` free
    coordinates (n,).  Outputs (written in place): ``phi`` (n_b, 3)
    [angle rad, cos, sin] (the trigonometry is done once per body),
    ``org`` (n_b, 2) [m], ``omega`` (n_b,) [rad/s], ``vorg`` (n_b, 2) [m/s],
    ``aorg`` (n_b, 2) velocity-product acceleration [m/s²], ``jo`` (n_b, 2, n),
    ``jw`` (n_b, n).  Bodies must be in topological order (parent < child).
    """
    nb = parent.shape[0]
    n = q.shape[0]
    for i in range(nb):
        p = parent[i]
        k = dof[i]
        qi = q[k] if k >= 0 else q_lock[i]
        qdi = qd[k] if k >= 0 else 0.0
        if p < 0:
            pphi, pox, poy, pom, pvx, pvy, pax, pay = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            cs, sn = 1.0, 0.0
            for c in range(n):
                jo[i, 0, c] = 0.0
                jo[i, 1, c] = 0.0
                jw[i, c] = 0.0
        else:
            pphi, pox, poy, pom = phi[p, 0], org[p, 0], org[p, 1], omega[p]
            cs, sn = phi[p, 1], phi[p, 2]
            pvx, pvy, pax, pay = vorg[p, 0], vorg[p, 1], aorg[p, 0], aorg[p, 1]
            for c in range(n):
                jo[i, 0, c] = jo[p, 0, c]
                jo[i, 1, c] = jo[p, 1, c]
                jw[i, c] = jw[p, c]
        lx, ly = origin[i, 0], origin[i, 1]
        if jtype[i] == PRISMATIC:
            lx += axis[i, 0] * qi
            ly += axis[i, 1] * qi
        rx = cs * lx - sn * ly            # parent-frame offset, world axes
        ry = sn * lx + cs * ly
        org[i, 0] = pox + rx
        org[i, 1] = poy + ry
        vx = pvx - pom * ry
        vy = pvy + pom * rx
        ax = pax - pom * pom * rx
        ay = pay - pom * pom * ry
        # origin Jacobian from the parent's rotation: d(R r)/dφ = perp(R r)
        if p >= 0:
            for c in range(n):
                jo[i, 0, c] += -ry * jw[p, c]
                jo[i, 1, c] += rx * jw[p, c]
        if jtype[i] == PRISMATIC:
            ux = cs * axis[i, 0] - sn * axis[i, 1]
            uy = sn * axis[i, 0] + cs * axis[i, 1]
            vx += ux * qdi
            vy += uy * qdi
            ax += -2.0 * pom * uy * qdi     # Coriolis 2 ω × (u q̇)
            ay += 2.0 * pom * ux * qdi
            if k >= 0:
                jo[i, 0, k] += ux
                jo[i, 1, k] += uy
            phi[i, 0] = pphi + angle0[i]
            omega[i] = pom
        else:
            phi[i, 0] = pphi + angle0[i] + qi
            omega[i] = pom + qdi
            if k >= 0:
                jw[i, k] += 1.0
        if jtype[i] == PRISMATIC and angle0[i] == 0.0:
            phi[i, 1] = cs
            phi[i, 2] = sn
        else:
            phi[i, 1] = math.cos(phi[i, 0])
            phi[i, 2] = math.sin(phi[i, 0])
        vorg[i, 0] = vx
        vorg[i, 1] = vy
        aorg[i, 0] = ax
        aorg[i, 1] = ay


@njit_inline
def point_kinematics(b, rx_local, ry_local, phi, org, omega, vorg, aorg, jo, jw, pos, vel,
                     acc_bias, jac) -> None:
    """World position, velocity, bias acceleration and Jacobian (2, n) of a body-fixed point."""
    cs, sn = phi[b, 1], phi[b, 2]
    rx = cs * rx_local - sn * ry_local
    ry = sn * rx_local + cs * ry_local
    w = omega[b]
    pos[0] = org[b, 0] + rx
    pos[1] = org[b, 1] + ry
    vel[0] = vorg[b, 0] - w * ry
    vel[1] = vorg[b, 1] + w * rx
    acc_bias[0] = aorg[b, 0] - w * w * rx
    acc_bias[1] = aorg[b, 1] - w * w * ry
    for c in range(jac.shape[1]):
        jac[0, c] = jo[b, 0, c] - ry * jw[b, c]
        jac[1, c] = jo[b, 1, c] + rx * jw[b, c]


@njit_inline
def mass_matrix_and_bias(mass, com, inertia, gravity_m_s2, phi, org, omega, vorg, aorg, jo, jw,
                         columns, m_out, h_out, pos, vel, acc, jac) -> None:
    """Joint-space mass matrix (n, n) and bias force h (n,) so that M q̈ + h = Q.

    ``columns`` (n_b, n + 1) is :func:`ancestor_columns`: body i's Jacobian
    columns can only be non-zero there, so the sums skip the others (whose
    terms are exact zeros: the result is the dense sum's, bit for bit).
    ``pos``, ``vel``, ``acc`` (2,) and ``jac`` (2, n) are scratch buffers.
    """
    n = m_out.shape[0]
    for r in range(n):
        h_out[r] = 0.0
        for c in range(n):
            m_out[r, c] = 0.0
    for i in range(mass.shape[0]):
        m = mass[i]
        if m <= 0.0 and inertia[i] <= 0.0:
            continue
        point_kinematics(i, com[i, 0], com[i, 1], phi, org, omega, vorg, aorg, jo, jw,
                         pos, vel, acc, jac)
        fx = m * acc[0]
        fy = m * (acc[1] + gravity_m_s2)
        n_cols = columns[i, 0]
        for ir in range(1, n_cols + 1):
            r = columns[i, ir]
            jr0, jr1, jwr = jac[0, r], jac[1, r], jw[i, r]
            h_out[r] += jr0 * fx + jr1 * fy
            if jr0 == 0.0 and jr1 == 0.0 and jwr == 0.0:
                continue
            for ic in range(ir, n_cols + 1):
                c = columns[i, ic]
                m_out[r, c] += m * (jr0 * jac[0, c] + jr1 * jac[1, c]) + inertia[i] * jwr * jw[i, c]
    for r in range(n):
        for c in range(r):
            m_out[r, c] = m_out[c, r]


def ancestor_columns(parent, dof, n) -> np.ndarray:
    """Free coordinates that move each body: (n_b, n + 1) int64, row i = [count, columns...].

    The columns of body i are the free coordinates of the joints from the
    world down to i, in increasing order (bodies are in topological order and
    coordinates are numbered in tree order); every other column of its
    origin and angle Jacobians is exactly zero.
    """
    nb = len(parent)
    out = np.zeros((nb, n + 1), dtype=np.int64)
    for i in range(nb):
        chain = []
        b = i
        while b >= 0:
            if dof[b] >= 0:
                chain.append(int(dof[b]))
            b = parent[b]
        chain.sort()
        out[i, 0] = len(chain)
        out[i, 1:1 + len(chain)] = chain
    return out


@njit_inline
def cholesky_solve(a, b, x, work) -> bool:
    """Solve a x = b for symmetric positive-definite ``a`` (n, n); ``work`` (n, n) scratch.

    Returns False if ``a`` is not positive definite (x untouched).
    """
    n = a.shape[0]
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= work[j, k] * work[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        work[j, j] = d
        for i in range(j + 1, n):
            t = a[i, j]
            for k in range(j):
                t -= work[i, k] * work[j, k]
            work[i, j] = t / d
    for i in range(n):                      # forward: L z = b
        t = b[i]
        for k in range(i):
            t -= work[i, k] * x[k]
        x[i] = t / work[i, i]
    for i in range(n - 1, -1, -1):          # back: L^T x = z
        t = x[i]
        for k in range(i + 1, n):
            t -= work[k, i] * x[k]
        x[i] = t / work[i, i]
    return True


class Tree:
    """Numba-ready arrays of one planar kinematic tree plus scratch buffers.

    ``names`` (n_b,) body names; ``joint_names`` names of the free
    coordinates in order.  All arrays are plain numpy so the plant kernel can
    take them as arguments.
    """

    def __init__(self, names, parent, jtype, origin, angle0, axis, dof, q_lock, mass, com,
                 inertia, joint_names):
        self.names = tuple(names)
        self.parent = np.asarray(parent, dtype=np.int64)
        self.jtype = np.asarray(jtype, dtype=np.int64)
        self.origin = np.asarray(origin, dtype=float).reshape(-1, 2)
        self.angle0 = np.asarray(angle0, dtype=float)
        self.axis = np.asarray(axis, dtype=float).reshape(-1, 2)
        self.dof = np.asarray(dof, dtype=np.int64)
        self.q_lock = np.asarray(q_lock, dtype=float)
        self.mass = np.asarray(mass, dtype=float)
        self.com = np.asarray(com, dtype=float).reshape(-1, 2)
        self.inertia = np.asarray(inertia, dtype=float)
        self.joint_names = tuple(joint_names)
        nb = len(self.names)
        n = int(self.dof.max()) + 1 if nb else 0
        self.n_dof = n
        for i, p in enumerate(self.parent):
            if p >= i:
                raise ValueError(f'body {self.names[i]!r}: parent must come before the child')
        self.phi = np.zeros((nb, 3))
        self.org = np.zeros((nb, 2))
        self.omega = np.zeros(nb)
        self.vorg = np.zeros((nb, 2))
        self.aorg = np.zeros((nb, 2))
        self.jo = np.zeros((nb, 2, n))
        self.jw = np.zeros((nb, n))
        self.columns = ancestor_columns(self.parent, self.dof, n)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def update(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Evaluate all body kinematics for free coordinates ``q``, ``qd`` (n,)."""
        tree_kinematics(self.parent, self.jtype, self.origin, self.angle0, self.axis, self.dof,
                        self.q_lock, np.asarray(q, float), np.asarray(qd, float), self.phi,
                        self.org, self.omega, self.vorg, self.aorg, self.jo, self.jw)

    def point(self, body: int, local_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position (2,), velocity (2,), Jacobian (2, n)) of a body-fixed point after update()."""
        pos, vel, acc = np.zeros(2), np.zeros(2), np.zeros(2)
        jac = np.zeros((2, self.n_dof))
        point_kinematics(body, float(local_m[0]), float(local_m[1]), self.phi, self.org,
                         self.omega, self.vorg, self.aorg, self.jo, self.jw, pos, vel, acc, jac)
        return pos, vel, jac

    def mass_matrix(self, gravity_m_s2: float) -> tuple[np.ndarray, np.ndarray]:
        """(M (n, n), h (n,)) at the last update()."""
        n = self.n_dof
        m, h = np.zeros((n, n)), np.zeros(n)
        mass_matrix_and_bias(self.mass, self.com, self.inertia, gravity_m_s2, self.phi,
                             self.org, self.omega, self.vorg, self.aorg, self.jo, self.jw,
                             self.columns, m, h,
                             np.zeros(2), np.zeros(2), np.zeros(2), np.zeros((2, n)))
        return m, h

    def kinetic_energy_j(self, q, qd) -> float:
        self.update(q, qd)
        m, _ = self.mass_matrix(0.0)
        qd = np.asarray(qd, float)
        return 0.5 * float(qd @ m @ qd)

    def potential_energy_j(self, q, gravity_m_s2: float) -> float:
        """Σ m g y_com [J]."""
        self.update(q, np.zeros(self.n_dof))
        e = 0.0
        for i in range(len(self.names)):
            if self.mass[i] > 0.0:
                pos, _, _ = self.point(i, self.com[i])
                e += self.mass[i] * gravity_m_s2 * pos[1]
        return e
