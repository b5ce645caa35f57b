"""The garment through a motion: ``full`` (the cloth simulated through the
whole motion on the moving body, the reference) and ``fast`` (the garment
skinned to each key pose, pushed out of the body and settled briefly).

Both take the body's skinning transforms as a function of time
(``transforms_at(t) -> (b, 4, 4)``, :mod:`.kinematics` and the motion's
sampling), the body's rig and the garment's skinning weights
(:mod:`.weights`).  Neither writes a file: the runner writes the frames.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gst_filters.drape.contact import BodySDF
from gst_filters.drape.params import DrapeParams
from gst_filters.errors import BadParameterError
from gst_filters.geometry.signed_distance import signed_distance
from gst_filters.poses import cloth as cl
from gst_filters.poses.body import check_rig_fits
from gst_filters.poses.kinematics import Rig
from gst_filters.poses.motion import skinning_frames
from gst_filters.poses.skinning import reskin, skin
from gst_filters.poses.spec import Motion
from gst_filters.poses.weights import SkinWeights, transfer_skin_weights
from gst_filters.settings import Settings, setting

__all__ = [
    "PoseClothParams",
    "GarmentFrames",
    "GarmentMotion",
    "MotionSamples",
    "motion_samples",
    "simulate_motion",
    "fast_key_poses",
    "garment_in_motion",
    "QUALITIES",
]

QUALITIES = ("full", "fast")


@dataclass(frozen=True)
class PoseClothParams(Settings):
    """Settings of the garment in motion (SI units).

    Attributes
    ----------
    fps : frames a second of the output (and of the body's signed distance).
    sdf_spacing : grid spacing of each frame's body signed distance (m).
    carry_near, carry_far, carry_free : cloth within ``carry_near`` of the
        skin moves with it, fading to the share ``carry_free`` of the skin's
        motion at ``carry_far`` (m) and beyond.
    preroll : A-pose settle before the motion starts (s).
    settle_steps : substeps of ``fast``'s settle at each key pose.
    settle_inertia : ``fast``'s settle feels the motion at the key pose: the
        fictitious forces of the body's root frame there (its acceleration,
        its turn's centrifugal, Coriolis and Euler terms), so that a turn
        flares a skirt and a hard stop swings it on.
    relax_rounds : ``fast``'s rounds of strain limit and push out before the
        settle (:func:`~.cloth.relax`).
    unstretch_iterations, unstretch_length : ``fast``'s global steps back
        towards the rest shape before those rounds, and their step length
        (:func:`~.cloth.unstretch`).
    chain_key_poses : ``fast``: each key pose starts from the garment of the
        one before it, carried by the skinning (:func:`~.skinning.reskin`),
        instead of from the garment as given.
    """

    STAGE = "pose"

    fps: float = setting(30.0, "Frames a second of the output and of the moving body", gt=0, mlx="Fps")
    sdf_spacing: float = setting(0.008, "Grid spacing of each frame's body signed distance (m)", gt=0)
    carry_near: float = setting(0.008, "Cloth this close to the skin moves with it (m)", ge=0)
    carry_far: float = setting(0.03, "Cloth this far from the skin moves with carry_free of it (m)", gt=0)
    carry_free: float = setting(0.5, "Share of the skin's motion that cloth far from it follows", ge=0, le=1)
    preroll: float = setting(0.25, "Settle in the A-pose before the motion starts (s)", ge=0)
    settle_steps: int = setting(24, "Substeps of the fast quality's settle at each key pose", ge=0, mlx="SettleSteps")
    settle_inertia: bool = setting(
        True, "Fast quality: the settle feels the body's acceleration and turn at each key pose"
    )
    relax_rounds: int = setting(4, "Strain-limit and push-out rounds of the fast quality before its settle", ge=0)
    unstretch_iterations: int = setting(
        100, "Global steps of the fast quality back towards the garment's rest shape, before its strain limit", ge=0
    )
    unstretch_length: float = setting(0.05, "Step length of the fast quality's global steps (m)", gt=0)
    chain_key_poses: bool = setting(
        True, "Fast quality: each key pose starts from the one before it, carried by the skinning"
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.carry_far <= self.carry_near:
            raise BadParameterError(
                f"{self.STAGE} setting 'carry_far' ({self.carry_far}) must exceed 'carry_near' ({self.carry_near})"
            )


@dataclass
class GarmentFrames:
    """The garment's frames in the world and their figures.

    Attributes
    ----------
    times : (T,) s; V : (T, n, 3) garment per frame; body : (T, nb, 3) body per frame.
    gates : list of per-frame dicts (:func:`~.cloth.frame_gates`).
    key : {key pose name: frame index}.
    stats : run figures (JSON-able, no times); seconds : stage times.
    """

    times: np.ndarray
    V: np.ndarray
    body: np.ndarray
    gates: list
    key: dict
    stats: dict
    seconds: dict = field(default_factory=dict)


#: each frame's body distance: exact this far inside and outside the skin (m)
SDF_BAND = (0.01, 0.02)
#: and only within the garment's box grown by this (m): more than the cloth
#: moves in a frame plus the carry's reach
SDF_BOX_MARGIN = 0.08


def _frame_sdf(B, body_F, X, spacing: float) -> BodySDF:
    """The body ``B``'s signed distance around the garment ``X``."""
    box = (X.min(axis=0) - SDF_BOX_MARGIN, X.max(axis=0) + SDF_BOX_MARGIN)
    return BodySDF(B, body_F, spacing=spacing, box=box, band=SDF_BAND)


@dataclass
class MotionSamples:
    """A motion's skinning transforms where the simulation reads them.

    Attributes
    ----------
    frames : (T, b, 4, 4) at the output frames' times ``times`` (T,).
    root : (S + 1, 4, 4) the root bone's at every substep's start, ``k dt``.
    dt : the substep (s); substeps : substeps a frame.
    """

    times: np.ndarray
    frames: np.ndarray
    root: np.ndarray
    dt: float
    substeps: int


def motion_samples(transforms_at_times, duration: float, fps: float, drape_dt: float, root: int) -> MotionSamples:
    """Sample ``transforms_at_times(times) -> (k, b, 4, 4)`` once: at the
    frames (``fps``) and at every substep (the largest substep no longer
    than ``drape_dt`` that divides a frame)."""
    n_frames = int(np.floor(duration * fps + 1e-9)) + 1
    times = np.arange(n_frames) / fps
    sub = max(1, int(np.ceil((1.0 / fps) / drape_dt - 1e-9)))
    dt = 1.0 / (fps * sub)
    n_sub = (n_frames - 1) * sub
    # one substep before the first and after the last, for the differences
    fine = (np.arange(-1, n_sub + 2)) * dt
    T = np.asarray(transforms_at_times(np.concatenate([times, fine])), dtype=np.float64)
    return MotionSamples(times, T[:n_frames], T[n_frames:, root], dt, sub)


def _to_frame(T_root, P):
    """World points ``P`` (k, 3) in the frame of ``T_root`` (4, 4, rigid)."""
    # einsum, not @: with pymeshlab loaded OpenBLAS runs (n, 3) x (3, 3) products far slower
    return np.einsum("nj,jk->nk", P - T_root[:3, 3], T_root[:3, :3])


def _in_frame(T_root, T):
    """Bone transforms ``T`` (b, 4, 4) seen from the frame of ``T_root``."""
    inv = np.eye(4)
    inv[:3, :3] = T_root[:3, :3].T
    inv[:3, 3] = -T_root[:3, :3].T @ T_root[:3, 3]
    return np.einsum("ij,bjk->bik", inv, T)


class _ExactDistance:
    """The exact signed distance of :class:`BodySDF`, without its grid."""

    def __init__(self, V, F):
        self.V, self.F = V, F

    def exact_signed_distance(self, X):
        return signed_distance(self.V, self.F, X)


def _check_fit(garment_V, body_V, body_F) -> float:
    """The garment must sit on the body in the A-pose: refuse one mostly
    inside it or far from it.  Returns the median distance to the skin."""
    d = np.asarray(signed_distance(body_V, body_F, garment_V), dtype=np.float64)
    inside = float((d < -0.005).mean())
    med = float(np.median(np.abs(d)))
    if inside > 0.05 or med > 0.08:
        raise BadParameterError(
            f"garment does not sit on the body: {inside * 100:.0f}% of its vertices more than 5 mm inside, "
            f"median distance to the skin {med * 1000:.0f} mm"
        )
    return med


def frame_motion(Tm, T0, Tp, h: float):
    """``(omega, alpha, acc)`` of a moving frame at ``T0`` from its
    transforms ``h`` before and after (central differences): its angular
    velocity and acceleration and its origin's acceleration, in its own axes."""
    wp = cl.rotation_log(T0[:3, :3].T @ Tp[:3, :3]) / h
    wm = cl.rotation_log(Tm[:3, :3].T @ T0[:3, :3]) / h
    acc = T0[:3, :3].T @ ((Tp[:3, 3] - 2.0 * T0[:3, 3] + Tm[:3, 3]) / (h * h))
    return 0.5 * (wp + wm), (wp - wm) / h, acc


def _world_inertia(T_root, motion3):
    """The fictitious acceleration of cloth in the world (callable of X,
    Vel) for a body whose root frame is ``T_root`` (4, 4) moving by
    ``motion3`` (:func:`frame_motion`): the frame's terms, taken in its
    axes and turned back (the world's gravity is the simulator's own)."""
    R, t = T_root[:3, :3], T_root[:3, 3]
    omega, alpha, acc = motion3

    def accel(X, Vel):
        a = cl.fictitious(
            np.einsum("nj,jk->nk", X - t, R), np.einsum("nj,jk->nk", Vel, R), np.eye(3), omega, alpha, acc, 0.0
        )
        return np.einsum("nk,jk->nj", a, R)

    return accel


@dataclass
class _Run:
    """The state of a ``full`` run between frames."""

    cloth: cl.Cloth  # with the motion's substep
    samples: MotionSamples
    rig: Rig
    body_V: np.ndarray
    body_F: np.ndarray
    bones: np.ndarray
    weights: np.ndarray
    prm: PoseClothParams
    X: np.ndarray | None = None
    Vel: np.ndarray | None = None
    sdf: BodySDF | None = None
    T: np.ndarray | None = None  # the bones' transforms of the last frame, in the root frame
    clock: dict = field(default_factory=lambda: {"preroll": 0.0, "sdf": 0.0, "carry": 0.0, "substeps": 0.0})

    def body_in_frame(self, k: int):
        T = self.samples.frames[k]
        Tf = _in_frame(self.samples.root[1 + k * self.samples.substeps], T)
        return Tf, skin(self.body_V, self.rig.vertex_bones, self.rig.vertex_weights, Tf)

    def accel(self, j: int):
        """The extra acceleration at substep ``j`` (callable of X, Vel)."""
        R = self.samples.root
        omega, alpha, acc = frame_motion(R[j], R[j + 1], R[j + 2], self.samples.dt)
        T0, g = R[j + 1], self.cloth.prm.gravity
        return lambda X, Vel: cl.fictitious(X, Vel, T0[:3, :3], omega, alpha, acc, g)

    def start(self) -> None:
        """The garment at the first frame, pushed out and settled (``preroll``)."""
        a = time.perf_counter()
        self.T, B = self.body_in_frame(0)
        self.X = skin(self.cloth.V0, self.bones, self.weights, self.T)
        self.sdf = _frame_sdf(B, self.body_F, self.X, self.prm.sdf_spacing)
        self.Vel = np.zeros_like(self.X)
        cl.push_out(self.X, self.sdf, self.cloth.prm.clearance, count=False)
        steps = int(round(self.prm.preroll / self.cloth.prm.dt))
        self.X, self.Vel = cl.settle(self.cloth, self.X, self.Vel, self.sdf, steps)
        self.clock["preroll"] += time.perf_counter() - a

    def advance(self, k: int) -> None:
        """From frame ``k - 1`` to frame ``k``: the new body, the carry, the substeps."""
        assert self.X is not None and self.Vel is not None and self.sdf is not None
        a = time.perf_counter()
        Tk, Bk = self.body_in_frame(k)
        dist, _ = self.sdf.query(self.X)
        sdf = _frame_sdf(Bk, self.body_F, self.X, self.prm.sdf_spacing)
        b = time.perf_counter()
        p = self.prm
        cl.carry(self.X, self.Vel, dist, self.bones, self.weights, self.T, Tk, p.carry_near, p.carry_far, p.carry_free)
        # the body's move into the cloth, undone before the substeps (whose
        # per-substep move limit a fast limb would outrun)
        cl.push_out(self.X, sdf, self.cloth.prm.clearance, rounds=2, count=False)
        cl.relax(self.cloth, self.X, sdf, 2)
        self.sdf, self.T = sdf, Tk
        c = time.perf_counter()
        j0 = (k - 1) * self.samples.substeps
        for j in range(j0, j0 + self.samples.substeps):
            self.X, self.Vel = cl.settle(self.cloth, self.X, self.Vel, sdf, 1, self.accel(j))
        self.clock["sdf"] += b - a
        self.clock["carry"] += c - b
        self.clock["substeps"] += time.perf_counter() - c


def simulate_motion(
    cloth: cl.Cloth,
    body_V,
    body_F,
    rig: Rig,
    garment_bones,
    garment_weights,
    samples: MotionSamples,
    key_times: dict,
    params: PoseClothParams | None = None,
    *,
    self_intersections=None,
    progress=None,
) -> GarmentFrames:
    """``full``: the cloth simulated through the motion on the moving body.

    Parameters
    ----------
    cloth : Cloth of the garment fitted on the body in the motion's first pose.
    body_V, body_F : the body in the A-pose; rig : its rig.
    garment_bones, garment_weights : (n, k) the garment's skinning weights.
    samples : the motion's transforms (:func:`motion_samples` at ``params.fps``).
    key_times : {name: time}; self_intersections : callable (V, F) -> (m,)
        bool, optional, checked at the key poses.
    """
    prm = params or PoseClothParams()
    run = _Run(
        cl.Cloth(**{**cloth.__dict__, "prm": cloth.prm.replace(dt=samples.dt)}),
        samples,
        rig,
        np.asarray(body_V, dtype=np.float64),
        np.asarray(body_F, dtype=np.int64),
        np.asarray(garment_bones, dtype=np.int64),
        np.asarray(garment_weights, dtype=np.float64),
        prm,
    )
    n_frames = len(samples.times)
    # the nearest frame (a key pose at the end of a motion whose duration is
    # not a whole number of frames: the last frame, not one past it)
    key_frames = {name: min(n_frames - 1, int(round(t * prm.fps))) for name, t in key_times.items()}
    frames_V = np.empty((n_frames, len(cloth.V0), 3))
    frames_B = np.empty((n_frames, len(run.body_V), 3))
    gates: list = []
    run.start()
    run.clock["gates"] = 0.0
    for k in range(n_frames):
        if k > 0:
            run.advance(k)
        a = time.perf_counter()
        assert run.X is not None and run.sdf is not None
        check = self_intersections if k in key_frames.values() else None
        g = cl.frame_gates(run.cloth, run.X, run.sdf, check)
        g["time_s"] = float(samples.times[k])
        gates.append(g)
        Troot = samples.root[1 + k * samples.substeps]
        frames_V[k] = np.einsum("nj,ij->ni", run.X, Troot[:3, :3]) + Troot[:3, 3]
        frames_B[k] = skin(run.body_V, rig.vertex_bones, rig.vertex_weights, samples.frames[k])
        run.clock["gates"] += time.perf_counter() - a
        if progress is not None:
            progress("full", k, g)
    stats = _summary(gates, key_frames, "full")
    stats.update({"substeps_per_frame": samples.substeps, "substep_s": samples.dt, "frames": n_frames})
    stats["params"] = prm.to_dict()
    return GarmentFrames(samples.times, frames_V, frames_B, gates, key_frames, stats, run.clock)


def fast_key_poses(
    cloth: cl.Cloth,
    body_V,
    body_F,
    rig: Rig,
    garment_bones,
    garment_weights,
    key_transforms: dict,
    key_times: dict,
    params: PoseClothParams | None = None,
    *,
    settle: bool = True,
    resolve: bool = True,
    self_intersections=None,
    key_motion: dict | None = None,
) -> GarmentFrames:
    """``fast``: the garment skinned to each key pose (dual quaternions),
    pushed out of the body (``resolve``), brought back towards its rest
    shape (:func:`~.cloth.unstretch`, :func:`~.cloth.relax`) and settled
    for ``settle_steps`` substeps (``settle``); the two switches give the
    baselines "skinned only" and "skinned + pushed out".  With
    ``chain_key_poses`` (and both switches) each key pose starts from the
    one before it, in time order.

    ``key_transforms``: {name: (b, 4, 4)} the skinning transforms of each
    key pose; ``key_times``: {name: time}; ``key_motion``: {name: (root
    transform (4, 4), :func:`frame_motion`)} of each key pose, which the
    settle feels with ``settle_inertia`` (None: a body at rest)."""
    prm = params or PoseClothParams()
    clock = {"sdf": 0.0, "skin": 0.0, "settle": 0.0, "gates": 0.0}
    names = sorted(key_times, key=lambda s: (key_times[s], s))
    Vb0 = np.asarray(body_V, dtype=np.float64)
    gb = np.asarray(garment_bones, dtype=np.int64)
    gw = np.asarray(garment_weights, dtype=np.float64)
    out_V, out_B, gates = [], [], []
    chain = settle and resolve and prm.chain_key_poses
    last = None  # (transforms, garment) of the key pose before, chained
    for name in names:
        a = time.perf_counter()
        T = key_transforms[name]
        B = skin(Vb0, rig.vertex_bones, rig.vertex_weights, T)
        rest = np.allclose(T, np.eye(4), atol=1e-12)  # the A-pose: the garment as given
        if rest:
            X = cloth.V0.copy()
        elif last is not None:
            X = reskin(last[1], gb, gw, last[0], T)
        else:
            X = skin(cloth.V0, gb, gw, T)
        # the A-pose needs no grid: its gates read the exact distance
        sdf: Any = _ExactDistance(B, body_F) if rest else _frame_sdf(B, body_F, X, prm.sdf_spacing)
        b = time.perf_counter()
        if resolve and not rest:
            cl.push_out(X, sdf, cloth.prm.clearance, count=False)
            if settle:
                cl.unstretch(cloth, X, sdf, prm.unstretch_iterations, prm.unstretch_length)
                cl.relax(cloth, X, sdf, prm.relax_rounds)
        c = time.perf_counter()
        if settle and prm.settle_steps and not rest:
            moving = prm.settle_inertia and key_motion is not None and name in key_motion
            accel = _world_inertia(*key_motion[name]) if moving else None  # type: ignore[index]
            X, _ = cl.settle(cloth, X, np.zeros_like(X), sdf, prm.settle_steps, accel)
        d = time.perf_counter()
        g = cl.frame_gates(cloth, X, sdf, self_intersections)
        g["time_s"] = float(key_times[name])
        gates.append(g)
        out_V.append(X)
        out_B.append(B)
        if chain:
            last = (T, X)
        clock["sdf"] += b - a
        clock["skin"] += c - b
        clock["settle"] += d - c
        clock["gates"] += time.perf_counter() - d
    key = {name: j for j, name in enumerate(names)}
    stats = _summary(gates, key, "fast")
    stats["params"] = prm.to_dict()
    times = np.array([key_times[s] for s in names], dtype=np.float64)
    return GarmentFrames(times, np.array(out_V), np.array(out_B), gates, key, stats, clock)


def _key_motion(motion: Motion, rig: Rig, keys: dict, h: float, root: int) -> dict:
    """{name: (root transform, :func:`frame_motion`)} at each key pose's
    time, by differences over ``h`` (s)."""
    names = list(keys)
    times = [keys[n] + d for n in names for d in (-h, 0.0, h)]
    R = np.asarray(skinning_frames(motion, rig, times), dtype=np.float64)[:, root].reshape(len(names), 3, 4, 4)
    return {n: (R[i, 1], frame_motion(R[i, 0], R[i, 1], R[i, 2], h)) for i, n in enumerate(names)}


def _summary(gates: list, key: dict, quality: str) -> dict:
    """The gates over all frames: the worst of each, and which frames fail."""
    pen = np.array([g["penetration_max_m"] for g in gates])
    st = np.array([g["stretch_max"] for g in gates])
    si = [g["self_intersecting_faces"] for g in gates if g["self_intersecting_faces"] is not None]
    return {
        "quality": quality,
        "penetration_max_m": float(pen.max()),
        "frames_over_1mm_inside": int((pen > 1e-3).sum()),
        "stretch_max": float(st.max()),
        "frames_over_stretch": int((st > 1.10).sum()),
        "self_intersecting_faces_at_key_poses": (int(max(si)) if si else None),
        "key_poses": {k: int(v) for k, v in key.items()},
        "seams": "welded (the garment's seams are single vertices; they cannot open)",
    }


@dataclass
class GarmentMotion:
    """A garment through a motion: its frames, its skinning weights and its cloth."""

    frames: GarmentFrames
    weights: SkinWeights
    cloth: cl.Cloth
    baselines: dict = field(default_factory=dict)


def garment_in_motion(
    garment_V,
    garment_F,
    body_V,
    body_F,
    rig: Rig,
    motion: Motion,
    quality: str = "full",
    params: PoseClothParams | None = None,
    *,
    weights=None,
    drape_params: DrapeParams | None = None,
    self_intersections=None,
    baselines: bool = False,
    progress=None,
) -> GarmentMotion:
    """The garment fitted on the body (A-pose) through ``motion``.

    ``quality``: ``"full"`` (:func:`simulate_motion`) or ``"fast"``
    (:func:`fast_key_poses`); ``weights``: the garment's SkinWeights
    (default: carried from the body, :func:`~.weights.transfer_skin_weights`);
    ``baselines`` (fast only): also the garment skinned only and skinned +
    pushed out, at the key poses.
    """
    if quality not in QUALITIES:
        raise BadParameterError(f"pose quality must be one of {', '.join(QUALITIES)}, got {quality!r}")
    prm = params or PoseClothParams()
    check_rig_fits(body_V, rig)
    sw = weights
    if sw is None:
        sw = transfer_skin_weights(body_V, body_F, rig.vertex_bones, rig.vertex_weights, garment_V, garment_F)
    if len(sw.bones) != len(garment_V):
        raise BadParameterError(f"skin weights: {len(sw.bones)} rows for a garment of {len(garment_V)} vertices")
    cloth = cl.cloth_from_garment(garment_V, garment_F, drape_params)
    _check_fit(cloth.V0, body_V, body_F)
    keys = {name: float(t) for name, t, _ in motion.key_poses()}
    if not keys:
        keys = {"end": float(motion.duration)}
    root = rig.index.get("root", 0)
    common = (cloth, body_V, body_F, rig, sw.bones, sw.weights)
    if quality == "full":
        samples = motion_samples(
            lambda ts: skinning_frames(motion, rig, ts), motion.duration, prm.fps, cloth.prm.dt, root
        )
        frames = simulate_motion(*common, samples, keys, prm, self_intersections=self_intersections, progress=progress)
        return GarmentMotion(frames, sw, cloth)
    names = list(keys)
    KT = dict(zip(names, skinning_frames(motion, rig, [keys[n] for n in names])))
    KM = _key_motion(motion, rig, keys, cloth.prm.dt, root) if prm.settle_inertia else None
    frames = fast_key_poses(*common, KT, keys, prm, self_intersections=self_intersections, key_motion=KM)
    out = GarmentMotion(frames, sw, cloth)
    if baselines:
        out.baselines["skinned"] = fast_key_poses(*common, KT, keys, prm, settle=False, resolve=False)
        out.baselines["skinned_pushed"] = fast_key_poses(*common, KT, keys, prm, settle=False)
    return out
