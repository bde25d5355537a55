"""Ground truth: the wrench each robot's grasp weld applies on the load, from MuJoCo's constraint solution.

For weld i (equality id `world.grasp_eqs[i]`, body1 = the robot's TCP, body2 = the load) the
solver's rows are those with `efc_type == mjCNSTR_EQUALITY` and `efc_id == eq`: 3 translation rows
and 3 rotation rows. Their generalized force is `efc_J[rows]ᵀ · efc_force[rows]` (the same product
MuJoCo sums into `qfrc_constraint`); its entries at the load's free-joint dofs are the generalized
force the weld applies on the load: a force in the world frame (linear dofs) and a moment about the
load frame's origin expressed in the load frame (angular dofs). `grasp_wrenches` rotates the moment
into the world frame and moves it to the grasp point (the weld's anchor on the load,
`eq_data[eq, 0:3]` in the load frame), where the weld's translation rows act, so what remains is the
weld's own torque.

Both Jacobian layouts are handled: dense (`efc_J` is nefc×nv, row-major) and sparse (CSR:
`efc_J_rownnz`, `efc_J_rowadr`, `efc_J_colind`). No Python loop over dofs or rows: it runs in the
server's 100 Hz recorder.

Timing: call it after `mj_step` (or `mj_forward`). It reads `xpos`/`xmat` as left by that call,
which are the kinematics the constraint Jacobian was built from (`mj_step` integrates the positions
afterwards without recomputing them), so frames and forces belong to the same instant.
Welds with body semantics only (how `World` builds them); an inactive weld has no rows: zeros.
"""

from __future__ import annotations

import mujoco
import numpy as np

_EQUALITY = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)


def weld_load_qfrc(world) -> np.ndarray:
    """N×6: each weld's generalized constraint force at the load's 6 free-joint dofs.

    [force (N, world frame), moment about the load origin (N·m, load frame)], exactly as MuJoCo
    lays out the free joint; the sum over welds is `qfrc_constraint` at those dofs when nothing
    else (contact, other equalities) acts on the load.
    """
    m, d = world.model, world.data
    eqs = np.asarray(world.grasp_eqs)
    out = np.zeros((len(eqs), 6))
    nefc = int(d.nefc)
    if nefc == 0 or len(eqs) == 0:
        return out
    robot_of_eq = np.full(m.neq, -1)
    robot_of_eq[eqs] = np.arange(len(eqs))
    rows = np.flatnonzero(d.efc_type[:nefc] == _EQUALITY)
    robot = robot_of_eq[d.efc_id[rows]]
    keep = robot >= 0
    rows, robot = rows[keep], robot[keep]
    if rows.size == 0:
        return out
    force = d.efc_force[rows]
    a = int(world.load_dof)
    if mujoco.mj_isSparse(m):
        nnz = d.efc_J_rownnz[rows]
        adr = d.efc_J_rowadr[rows]
        # flat index of every stored entry of the selected rows, row after row
        first = np.cumsum(nnz) - nnz
        idx = np.repeat(adr - first, nnz) + np.arange(int(nnz.sum()))
        cols = d.efc_J_colind[idx]
        sel = (cols >= a) & (cols < a + 6)
        np.add.at(
            out, (np.repeat(robot, nnz)[sel], cols[sel] - a), d.efc_J[idx[sel]] * np.repeat(force, nnz)[sel]
        )
    else:
        J = d.efc_J[: nefc * m.nv].reshape(nefc, m.nv)
        np.add.at(out, robot, J[rows, a : a + 6] * force[:, None])
    return out


def grasp_points(world) -> np.ndarray:
    """N×3 world positions of the weld anchors on the load (the grasp points), in m."""
    d = world.data
    b = world.load_body
    R = d.xmat[b].reshape(3, 3)
    anchors = world.model.eq_data[np.asarray(world.grasp_eqs), 0:3]
    return anchors @ R.T + d.xpos[b]


def qfrc_to_wrench(world, qfrc: np.ndarray, points: np.ndarray) -> np.ndarray:
    """K×6 generalized forces at the load's free joint → [force, moment about points[k]], world frame."""
    d = world.data
    b = world.load_body
    R = d.xmat[b].reshape(3, 3)
    qfrc = np.atleast_2d(qfrc)
    f = qfrc[:, :3]
    m_origin = qfrc[:, 3:] @ R.T  # load frame → world, about the load origin
    m_point = m_origin + np.cross(d.xpos[b] - points, f)  # M_p = M_o + (o − p) × f
    return np.hstack([f, m_point])


def grasp_wrenches(world, points: np.ndarray | None = None) -> np.ndarray:
    """N×6: the wrench robot i's weld applies ON THE LOAD.

    [force (N), moment about robot i's grasp point (N·m)], both in the world frame. Zeros for a
    weld that is not active. The forces of a load held still sum to m·g upward. `points`: the
    grasp points if already computed (`grasp_points`).
    """
    if points is None:
        points = grasp_points(world)
    return qfrc_to_wrench(world, weld_load_qfrc(world), points)
