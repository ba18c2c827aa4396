"""Pose tracking over time: an error-state Kalman filter on R^3 x SO(3) and its RTS smoother (thesis §4.1.2).

The thesis filters a 12-vector of position, Euler angles and their velocities; Euler angles wrap
at ±pi and lock at ±pi/2, so here the rotation is kept as a rotation matrix and only its small
perturbation is a vector: the state is (p, v, R, w) with constant-velocity motion
p' = p + v dt, R' = exp(w dt) R (w the world-frame angular velocity), and the 12-d error state
(dp, dv, dtheta, dw) with R = exp(dtheta) R_hat. A measurement z = (p_z, R_z) gives the innovation
(p_z - p, log(R_z R^T)); the update is mu = mu~ + K (z - H mu~) with K = P~ H^T (H P~ H^T + R)^-1
(the corrected form of the thesis's update). Frames without a measurement are filled by the
prediction (forward filter) or, after the Rauch-Tung-Striebel backward pass, by the smoothed
interpolation; their covariance grows with the gap.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import DataError
from .compounds import CompoundObservation
from .so3 import left_jacobian as _left_jacobian

__all__ = ["TrackerSettings", "TrackedPoses", "track_poses", "track_observations", "per_frame_poses"]

_I3 = np.eye(3)


@dataclass(frozen=True)
class TrackerSettings:
    """Process noise, outlier gate and initial uncertainty of the pose tracker."""

    acceleration_noise: float = 0.5          # q_a: spectral density of the white linear acceleration (m^2/s^3)
    angular_acceleration_noise: float = 2.0  # q_alpha: same for the angular acceleration (rad^2/s^3)
    gate_chi2: float | None = 40.0           # reject a measurement whose squared Mahalanobis innovation exceeds this
    reset_after: int = 3                     # after this many rejections in a row, restart the track at the measurement
    smooth: bool = True                      # run the RTS backward pass (offline recordings); False = causal filter
    initial_velocity_std: float = 1.0        # m/s
    initial_angular_velocity_std: float = 3.0  # rad/s
    resolve_flips: bool = True               # offline (smooth): choose each frame's IPPE hypothesis by the most
                                             # consistent branch over all frames (perception/flips.py) before filtering
    hold_ends: bool = True                   # offline (smooth): frames before the first / after the last accepted
                                             # measurement of a body resting there keep that frame's pose (zero
                                             # velocity) instead of extrapolating a velocity nothing measures any more


@dataclass(frozen=True)
class TrackedPoses:
    """A tracked pose trajectory with its velocities, 12x12 error covariances and which frames were measured."""

    t: np.ndarray                 # (T,)
    position: np.ndarray          # (T, 3)
    quat: np.ndarray              # (T, 4) xyzw, sign-continuous
    velocity: np.ndarray          # (T, 3)
    angular_velocity: np.ndarray  # (T, 3) world frame
    covariance: np.ndarray        # (T, 12, 12) over (dp, dv, dtheta, dw)
    measured: np.ndarray          # (T,) bool: a measurement was given and passed the gate
    rejected: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # (T,) measurement given but gated out
    resets: tuple[int, ...] = ()  # frames where the track restarted: the body jumped beyond the motion model's gate

    @property
    def position_std(self) -> np.ndarray:
        """(T,) RMS per-axis position standard deviation (m)."""
        return np.sqrt(np.trace(self.covariance[:, 0:3, 0:3], axis1=1, axis2=2) / 3.0)

    @property
    def rotation_std(self) -> np.ndarray:
        """(T,) RMS per-axis rotation standard deviation (rad)."""
        return np.sqrt(np.trace(self.covariance[:, 6:9, 6:9], axis1=1, axis2=2) / 3.0)


@dataclass
class _State:
    p: np.ndarray
    v: np.ndarray
    R: np.ndarray
    w: np.ndarray

    def plus(self, d: np.ndarray) -> "_State":
        return _State(self.p + d[0:3], self.v + d[3:6], Rotation.from_rotvec(d[6:9]).as_matrix() @ self.R, self.w + d[9:12])

    def minus(self, other: "_State") -> np.ndarray:
        dtheta = Rotation.from_matrix(self.R @ other.R.T).as_rotvec()
        return np.concatenate([self.p - other.p, self.v - other.v, dtheta, self.w - other.w])


def _predict(x: _State, P: np.ndarray, dt: float, s: TrackerSettings) -> tuple[_State, np.ndarray, np.ndarray]:
    phi = x.w * dt
    exp_phi = Rotation.from_rotvec(phi).as_matrix()
    F = np.eye(12)
    F[0:3, 3:6] = dt * _I3
    F[6:9, 6:9] = exp_phi
    F[6:9, 9:12] = dt * _left_jacobian(phi)
    Q = np.zeros((12, 12))
    for block, q in ((0, s.acceleration_noise), (6, s.angular_acceleration_noise)):
        Q[block:block + 3, block:block + 3] = q * dt**3 / 3.0 * _I3
        Q[block:block + 3, block + 3:block + 6] = Q[block + 3:block + 6, block:block + 3] = q * dt**2 / 2.0 * _I3
        Q[block + 3:block + 6, block + 3:block + 6] = q * dt * _I3
    return _State(x.p + x.v * dt, x.v.copy(), exp_phi @ x.R, x.w.copy()), F @ P @ F.T + Q, F


_H = np.zeros((6, 12))
_H[0:3, 0:3] = _I3
_H[3:6, 6:9] = _I3


def track_poses(t: np.ndarray, positions: np.ndarray, quats: np.ndarray, sigma_position: np.ndarray | float,
                sigma_rotation: np.ndarray | float, settings: TrackerSettings | None = None,
                alternative_positions: np.ndarray | None = None,
                alternative_quats: np.ndarray | None = None) -> TrackedPoses:
    """Filter (and by default smooth) a pose trajectory with gaps; rows of NaN mark frames without a measurement.

    ``positions`` (T, 3), ``quats`` (T, 4) xyzw, per-frame per-axis measurement sigmas (T,) or scalars.
    Optional alternatives (same shapes, NaN where none) are second hypotheses of a measurement (a
    marker's planar flip ambiguity): offline (``smooth`` and ``resolve_flips``) the branch consistent over all
    frames is chosen first (:func:`dbnimit.perception.flips.consistent_branch`); otherwise the one with the
    smaller Mahalanobis innovation is used.
    Measurements failing the chi-square gate are skipped. The body *jumped* when the measurement after a rejected
    one agrees with it (a body at rest between them, within the gate) better than with the track, or after
    ``reset_after`` rejections in a row: the track restarts at the first rejected measurement, the smoother does
    not cross the restart, and ``TrackedPoses.resets`` lists it (a wrong start cannot lock the track out).
    Returns poses for every frame: measured frames stabilised, gaps filled.
    """
    s = TrackerSettings() if settings is None else settings
    t = np.asarray(t, float)
    positions = np.asarray(positions, float)
    quats = np.asarray(quats, float)
    T = t.shape[0]
    if t.ndim != 1 or positions.shape != (T, 3) or quats.shape != (T, 4):
        raise DataError(f"track_poses: expected t (T,), positions (T, 3), quats (T, 4); got {t.shape}, "
                        f"{positions.shape}, {quats.shape}")
    if T > 1 and np.any(np.diff(t) <= 0):
        raise DataError("track_poses: timestamps must be strictly increasing")
    sig_p = np.broadcast_to(np.asarray(sigma_position, float), (T,))
    sig_r = np.broadcast_to(np.asarray(sigma_rotation, float), (T,))
    has = np.all(np.isfinite(positions), axis=1) & np.all(np.isfinite(quats), axis=1)
    alt_p = np.full((T, 3), np.nan) if alternative_positions is None else np.asarray(alternative_positions, float)
    alt_q = np.full((T, 4), np.nan) if alternative_quats is None else np.asarray(alternative_quats, float)
    if alt_p.shape != (T, 3) or alt_q.shape != (T, 4):
        raise DataError(f"track_poses: expected alternatives (T, 3) and (T, 4), got {alt_p.shape}, {alt_q.shape}")
    has_alt = has & np.all(np.isfinite(alt_p), axis=1) & np.all(np.isfinite(alt_q), axis=1)
    if not has.any():
        raise DataError("track_poses: no frame has a measurement; nothing to track")
    if s.smooth and s.resolve_flips and has_alt.any():
        from .flips import consistent_branch

        swap = consistent_branch(t, np.where(has[:, None], quats, np.nan), np.where(has_alt[:, None], alt_q, np.nan),
                                 positions, alt_p, sig_r, sig_p) & has_alt
        positions, quats = positions.copy(), quats.copy()
        positions[swap], quats[swap] = alt_p[swap], alt_q[swap]
        has_alt = np.zeros(T, bool)  # the branch is chosen: the filter takes it as measured
    first = int(np.argmax(has))
    x = _State(positions[first].copy(), np.zeros(3), Rotation.from_quat(quats[first]).as_matrix(), np.zeros(3))
    # the first measurement is at least as uncertain as itself; velocities are unknown
    def initial_covariance(k: int) -> np.ndarray:
        return np.diag(np.r_[np.full(3, max(sig_p[k], 1e-3) ** 2 * 1e4), np.full(3, s.initial_velocity_std**2),
                             np.full(3, min(max(sig_r[k], 1e-3) ** 2 * 1e4, np.pi**2)),
                             np.full(3, s.initial_angular_velocity_std**2)])

    def agreement(a: int, b: int) -> float:
        """Squared Mahalanobis distance between measurements a and b of a body at rest between them."""
        dt = t[b] - t[a]
        var_p = sig_p[a] ** 2 + sig_p[b] ** 2 + s.acceleration_noise * dt**3 / 3.0
        var_r = sig_r[a] ** 2 + sig_r[b] ** 2 + s.angular_acceleration_noise * dt**3 / 3.0
        dp = positions[b] - positions[a]
        dr = (Rotation.from_quat(quats[b]) * Rotation.from_quat(quats[a]).inv()).magnitude()
        return float(dp @ dp / var_p + dr**2 / var_r)

    P = initial_covariance(first)
    run_of_rejections = 0
    filtered, filtered_P, predicted, predicted_P, transitions = [], [], [None], [None], [None]
    measured = np.zeros(T, bool)
    rejected = np.zeros(T, bool)
    resets: list[int] = []
    k = 0
    while k < T:
        if k > 0:
            x, P, F = _predict(x, P, t[k] - t[k - 1], s)
            predicted.append(x)
            predicted_P.append(P)
            transitions.append(F)
        if has[k]:
            Rn = np.diag(np.r_[np.full(3, sig_p[k] ** 2), np.full(3, sig_r[k] ** 2)])
            S = _H @ P @ _H.T + Rn
            hypotheses = [(positions[k], quats[k])] + ([(alt_p[k], alt_q[k])] if has_alt[k] else [])
            scored = []
            for p_z, q_z in hypotheses:
                Rz = Rotation.from_quat(q_z).as_matrix()
                innovation = np.concatenate([p_z - x.p, Rotation.from_matrix(Rz @ x.R.T).as_rotvec()])
                scored.append((float(innovation @ np.linalg.solve(S, innovation)), innovation, p_z, Rz))
            mahalanobis, innovation, p_z, Rz = min(scored, key=lambda item: item[0]) if k != first else scored[0]
            jumped = False
            if run_of_rejections > 0 and s.gate_chi2 is not None:
                # the measurement agrees with the rejected one before it rather than with the track: a jump
                d_jump = agreement(_first_of_run(has, rejected, k), k)
                jumped = d_jump <= s.gate_chi2 and d_jump < mahalanobis
            if s.gate_chi2 is not None and k != first and (mahalanobis > s.gate_chi2 or jumped):
                if not jumped:
                    rejected[k] = True
                    run_of_rejections += 1
                if jumped or run_of_rejections >= s.reset_after:
                    # the body jumped (the measurements agree with each other, not with the track): a new segment
                    # starts at the first rejected frame and the frames since are estimated again within it
                    start = _first_of_run(has, rejected, k)
                    # predicted[start] stays: it is used by no segment's backward pass
                    del filtered[start:], filtered_P[start:], predicted[start + 1:], predicted_P[start + 1:]
                    del transitions[start + 1:]
                    measured[start:k + 1] = False
                    rejected[start:k + 1] = False
                    resets.append(start)
                    x = _State(positions[start].copy(), np.zeros(3), Rotation.from_quat(quats[start]).as_matrix(),
                               np.zeros(3))
                    P = initial_covariance(start)
                    run_of_rejections = 0
                    measured[start] = True
                    filtered.append(x)
                    filtered_P.append(P)
                    k = start + 1
                    continue
            else:
                K = np.linalg.solve(S, _H @ P).T
                x = x.plus(K @ innovation)
                IKH = np.eye(12) - K @ _H
                P = IKH @ P @ IKH.T + K @ Rn @ K.T
                measured[k] = True
                run_of_rejections = 0
        filtered.append(x)
        filtered_P.append(P)
        k += 1
    states, covs = filtered, filtered_P
    if s.smooth:
        states, covs = list(filtered), list(filtered_P)
        bounds = [0, *resets, T]
        for lo, hi in zip(bounds[:-1], bounds[1:]):     # the backward pass stays inside each segment
            states[lo:hi], covs[lo:hi] = _rts(filtered[lo:hi], filtered_P[lo:hi], [None] + predicted[lo + 1:hi],
                                              [None] + predicted_P[lo + 1:hi], [None] + transitions[lo + 1:hi])
        if s.hold_ends and measured.any():
            # a target plate covered by the placed object for the last 8 frames turned 6 deg per frame on the
            # extrapolated angular velocity of its noise (132 deg by the end; pick_and_place demonstrator seed 0)
            seen = np.flatnonzero(measured)
            for ends, near in ((range(seen[0]), seen[:HOLD_FRAMES]), (range(seen[-1] + 1, T), seen[-HOLD_FRAMES:][::-1])):
                rest = _resting(positions[near], quats[near])
                if len(ends) and rest is not None:      # the pose of the end's nearest measured frame that rests
                    ref = states[near[rest]]
                    for k in ends:
                        states[k] = _State(ref.p.copy(), np.zeros(3), ref.R.copy(), np.zeros(3))
    quat_out = Rotation.from_matrix(np.array([st.R for st in states])).as_quat()
    for k in range(1, T):  # sign-continuous quaternions (q and -q are the same rotation)
        if quat_out[k] @ quat_out[k - 1] < 0:
            quat_out[k] = -quat_out[k]
    return TrackedPoses(t=t.copy(), position=np.array([st.p for st in states]), quat=quat_out,
                        velocity=np.array([st.v for st in states]), angular_velocity=np.array([st.w for st in states]),
                        covariance=np.array(covs), measured=measured, rejected=rejected, resets=tuple(resets))


HOLD_FRAMES = 5
"""Measured frames at either end of a track that decide whether the body rests there (``hold_ends``)."""
REST_POSITION = 0.02
"""m: a body whose last (first) measured positions stay this close to their median rests there ..."""
REST_ANGLE = np.radians(5.0)
"""... with its rotations this close (measured noise of a single 8 cm marker at 1.2 m: a few mm, about 1 deg)."""


def _resting(positions: np.ndarray, quats: np.ndarray) -> int | None:
    """Index of the first of the measured poses (k, 3), (k, 4) within REST_POSITION / REST_ANGLE of their median
    pose, if all but at most one of them are (the body rests there; the one outside is an outlier such as a
    marker half covered as it disappears), else None."""
    if len(positions) < 3:
        return None
    R = Rotation.from_quat(quats)
    centre_p, centre_R = np.median(positions, axis=0), R.mean()
    ok = (np.linalg.norm(positions - centre_p, axis=1) <= REST_POSITION) & ((centre_R.inv() * R).magnitude() <= REST_ANGLE)
    return int(np.argmax(ok)) if ok.sum() >= len(ok) - 1 else None


def _first_of_run(has: np.ndarray, rejected: np.ndarray, k: int) -> int:
    """The first frame of the run of rejected measurements that ends at ``k`` (frames without one skipped)."""
    start = k
    i = k - 1
    while i >= 0 and (rejected[i] or not has[i]):
        if rejected[i]:
            start = i
        i -= 1
    return start


def _rts(filtered: list[_State], filtered_P: list[np.ndarray], predicted: list, predicted_P: list,
         transitions: list) -> tuple[list[_State], list[np.ndarray]]:
    """Rauch-Tung-Striebel backward pass in the error state: x_k = x_k|k (+) G (x_k+1 (-) x_k+1|k)."""
    T = len(filtered)
    states, covs = list(filtered), list(filtered_P)
    for k in range(T - 2, -1, -1):
        G = filtered_P[k] @ transitions[k + 1].T @ np.linalg.inv(predicted_P[k + 1])
        states[k] = filtered[k].plus(G @ states[k + 1].minus(predicted[k + 1]))
        covs[k] = filtered_P[k] + G @ (covs[k + 1] - predicted_P[k + 1]) @ G.T
    return states, covs


def track_observations(t: np.ndarray, observations: Sequence[CompoundObservation | None],
                       settings: TrackerSettings | None = None) -> TrackedPoses:
    """Track one compound through per-frame observations (``None`` where it was not seen)."""
    T = len(observations)
    positions, alt_p = np.full((T, 3), np.nan), np.full((T, 3), np.nan)
    quats, alt_q = np.full((T, 4), np.nan), np.full((T, 4), np.nan)
    sig_p = np.ones(T)
    sig_r = np.ones(T)
    for k, obs in enumerate(observations):
        if obs is not None:
            positions[k], quats[k], sig_p[k], sig_r[k] = obs.position, obs.quat, obs.sigma_position, obs.sigma_rotation
            if obs.alternative_quat is not None:
                alt_p[k], alt_q[k] = obs.alternative_position, obs.alternative_quat
    return track_poses(t, positions, quats, sig_p, sig_r, settings, alt_p, alt_q)


def per_frame_poses(t: np.ndarray, observations: Sequence[CompoundObservation | None]) -> TrackedPoses:
    """Stills: each frame's own observation, nothing carried between frames (no motion model); a frame where the
    body was not seen takes the nearest frame's observation (``measured`` False, its σ 10 × larger)."""
    T = len(observations)
    seen = np.array([o is not None for o in observations])
    if not seen.any():
        raise DataError("per_frame_poses: no frame has a measurement")
    idx = np.flatnonzero(seen)
    nearest = [int(idx[np.argmin(np.abs(idx - k))]) for k in range(T)]
    obs = [observations[j] for j in nearest]
    cov = np.zeros((T, 12, 12))
    for k, o in enumerate(obs):
        scale = 1.0 if seen[k] else 10.0
        cov[k] = np.diag(np.r_[np.full(3, (scale * o.sigma_position) ** 2), np.zeros(3),
                               np.full(3, (scale * o.sigma_rotation) ** 2), np.zeros(3)])
    quat = np.array([o.quat for o in obs])
    for k in range(1, T):
        if quat[k] @ quat[k - 1] < 0:
            quat[k] = -quat[k]
    return TrackedPoses(t=np.asarray(t, float).copy(), position=np.array([o.position for o in obs]), quat=quat,
                        velocity=np.zeros((T, 3)), angular_velocity=np.zeros((T, 3)), covariance=cov, measured=seen,
                        rejected=np.zeros(T, bool))
