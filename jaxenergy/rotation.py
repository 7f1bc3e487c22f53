"""Tool orientation from the task angles of Eq. 7.

Convention (docs/model.md, "Tasks, orientation and inverse kinematics"): ``[roll, pitch, yaw]`` with
``R = Rx(yaw) Ry(pitch) Rz(roll)``; roll turns about the tool approach axis z6.
With ``[0, 0, 3 pi / 2]`` the approach axis points along +Y of the base (paper, test-case 1).
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxenergy import _algebra as A


def rpy_matrix_cs(roll, pitch, yaw):
    """Rotation ``Rx(yaw) Ry(pitch) Rz(roll)`` as row tuples from ``(cos, sin)`` pairs.

    The one implementation of Eq. 7's rotation; the pairs may be scalars, arrays or Taylor
    jets (:class:`jaxenergy._algebra.J2`).
    """
    (cr, sr), (cp, sp), (cy, sy) = roll, pitch, yaw
    # Ry(p) Rz(r)
    ryz = ((cp * cr, -cp * sr, sp), (sr, cr, 0.0 * cr), (-sp * cr, sp * sr, cp))
    # Rx(y) @ ryz
    return (
        ryz[0],
        A.sub(A.scale(cy, ryz[1]), A.scale(sy, ryz[2])),
        A.add(A.scale(sy, ryz[1]), A.scale(cy, ryz[2])),
    )


def rpy_to_matrix(rpy):
    """Rotation matrix (3, 3) of task angles ``[roll, pitch, yaw]`` (Eq. 7)."""
    return A.mat_to_array(rpy_matrix_cs(*[(jnp.cos(rpy[i]), jnp.sin(rpy[i])) for i in range(3)]))
