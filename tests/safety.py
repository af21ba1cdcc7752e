"""Limit checks on an emitted joint trajectory, from finite differences of q alone."""

import numpy as np

TOL = 1e-9


def limit_violations(robot, dt_s, q_traj, qd0=None, tol=TOL):
    """Count samples outside q, qdot, qddot limits in q_traj (T+1, ..., 6), q_traj[0] the start at rest.

    qdot and qddot are Euler differences of the emitted q (the platform is at rest before q_traj[0]
    unless qd0 is given). NaN counts as a violation.
    """
    lim = robot.limits
    q = np.asarray(q_traj, dtype=np.float64)
    qd = np.diff(q, axis=0) / dt_s
    start = np.zeros_like(q[:1]) if qd0 is None else np.asarray(qd0)[None]
    qdd = np.diff(np.concatenate([start, qd], axis=0), axis=0) / dt_s
    bad = np.isnan(q).sum() + np.isnan(qd).sum() + np.isnan(qdd).sum()
    bad += np.sum((q < lim.q_min_rad - tol) | (q > lim.q_max_rad + tol))
    bad += np.sum(np.abs(qd) > lim.qd_max_rad_s + tol)
    bad += np.sum(np.abs(qdd) > lim.qdd_max_rad_s2 + tol)
    return int(bad)
