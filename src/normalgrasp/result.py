"""The detector's output: :class:`GraspResult`, ranked grasps in the world frame, and its
serialisers (``grasps.json``, schema ``normalgrasp.grasps/1``; GraspNet-1Billion's
``GraspGroup`` array; a terminal table)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import __version__
from .frames import graspnet_rotation_from_gripper, quaternion_wxyz_from_matrix
from .ranking import band, separations

SCHEMA = "normalgrasp.grasps/1"
REJECTED_IN_JSON = 100  # the best rejected candidates written to grasps.json, for viewers

if TYPE_CHECKING:
    from .config import DetectorConfig


@dataclass
class GraspResult:
    """Ranked grasps in the world frame.

    grasps2world : (k, 4, 4) gripper2world poses (columns closing x, y, approach z; origin the grasp centre)
    widths : (k,) distance between the two contacts, m
    openings : (k,) opening to command before closing, m
    scores : (k,) in (0, 1]
    contacts_world : (k, 2, 3) centroids of the left and right pads' contact points, m
    object_ids : (k,) object cluster each grasp is on
    reason : why there is no grasp, or None
    report : one dict per stage: seconds, counts in and out
    robustness : (k,) fraction of poses perturbed by a few mm and degrees that still hold
    robust_scores : (k,) mean score over those poses (0 where one does not hold): the ranking key
    guessed_contacts : (k,) bool, a pad's contacts include points guessed by completion
    friction_cone : (k,) of the perturbed poses that hold, the fraction whose contacts are
        antipodal within the pads' friction cone (NaN without the robustness stage)
    contact_areas : (k, 2) m^2, each pad's face covered by its contact points (:mod:`normalgrasp.holding`)
    gravity_levers : (k,) m, gravity's lever arm about the grasp axis from the object's centroid
    holding : (k,) chance (0-1) that the pads' friction holds the object against gravity's torque
        about the grasp axis, over a range of densities (:mod:`normalgrasp.holding`); ranked on
    centre_offsets : (k,) m, how far the grasp centre lies beyond the contacts' midpoint along the
        closing axis (+x): where the far contact was guessed, that pad gets more room
    warnings : one line each: what the input got wrong and the detector corrected or could not check
    """

    grasps2world: np.ndarray
    widths: np.ndarray
    openings: np.ndarray
    scores: np.ndarray
    contacts_world: np.ndarray
    object_ids: np.ndarray
    reason: str | None
    report: list
    config: DetectorConfig
    source: str = "<array>"
    plane: list | None = None
    camera_position_world: np.ndarray | None = None
    rejected: dict = field(default_factory=dict)
    robustness: "np.ndarray | None" = None
    robust_scores: "np.ndarray | None" = None
    guessed_contacts: "np.ndarray | None" = None
    friction_cone: "np.ndarray | None" = None
    contact_areas: "np.ndarray | None" = None
    gravity_levers: "np.ndarray | None" = None
    holding: "np.ndarray | None" = None
    centre_offsets: "np.ndarray | None" = None
    warnings: list = field(default_factory=list)

    def __post_init__(self):
        k = len(self.scores)
        if self.robustness is None:
            self.robustness = np.ones(k)
        if self.robust_scores is None:
            self.robust_scores = np.asarray(self.scores, dtype=float).copy()
        if self.guessed_contacts is None:
            self.guessed_contacts = np.zeros(k, bool)
        if self.friction_cone is None:
            self.friction_cone = np.full(k, np.nan)
        if self.contact_areas is None:
            self.contact_areas = np.full((k, 2), np.nan)
        if self.gravity_levers is None:
            self.gravity_levers = np.full(k, np.nan)
        if self.holding is None:
            self.holding = np.full(k, np.nan)
        if self.centre_offsets is None:
            self.centre_offsets = np.zeros(k)

    def __len__(self) -> int:
        return len(self.scores)

    @property
    def separations(self) -> np.ndarray:
        """``(k,)`` distance (m) from each grasp centre to the nearest better-ranked one (inf for rank 1)."""
        return separations(self.grasps2world)

    @property
    def confidences(self) -> np.ndarray:
        """``(k,)`` the benchmark's observed success rate of grasps like each one (:mod:`normalgrasp.confidence`)."""
        from .confidence import predict

        if not len(self):
            return np.zeros(0)
        return predict(self.scores, self.robustness, self.guessed_contacts, self.widths, self.openings,
                       self.config.gripper.max_opening)

    @property
    def bands(self) -> list:
        return [band(s) for s in self.scores]

    @property
    def seconds(self) -> float:
        return float(sum(s["seconds"] for s in self.report))

    def to_dict(self, timing: bool = True) -> dict:
        quats = quaternion_wxyz_from_matrix(self.grasps2world[:, :3, :3]) if len(self) else np.zeros((0, 4))
        confidences, gaps = self.confidences, self.separations
        grasps = []
        for r in range(len(self)):
            T = self.grasps2world[r]
            grasps.append({
                "rank": r + 1,
                "score": _f(self.scores[r]),
                "band": band(self.scores[r]),
                "robustness": _f(self.robustness[r]),
                "robust_score": _f(self.robust_scores[r]),
                "confidence": _f(confidences[r]),
                "guessed_contacts": bool(self.guessed_contacts[r]),
                "friction_cone": None if np.isnan(self.friction_cone[r]) else _f(self.friction_cone[r]),
                "contact_areas": [None if np.isnan(a) else _f(a) for a in self.contact_areas[r]],
                "gravity_lever": None if np.isnan(self.gravity_levers[r]) else _f(self.gravity_levers[r]),
                "holding": None if np.isnan(self.holding[r]) else _f(self.holding[r]),
                "separation": None if not np.isfinite(gaps[r]) else _f(gaps[r]),
                "width": _f(self.widths[r]),
                "opening": _f(self.openings[r]),
                "centre_offset": _f(self.centre_offsets[r]),
                "position": _fl(T[:3, 3]),
                "rotation": [_fl(row) for row in T[:3, :3]],
                "quaternion_wxyz": _fl(quats[r]),
                "approach": _fl(T[:3, 2]),
                "closing": _fl(T[:3, 0]),
                "pose": [_fl(row) for row in T],
                "contacts": [_fl(c) for c in self.contacts_world[r]],
                "object_id": int(self.object_ids[r]),
            })
        stages = [{k: (v if k != "seconds" or timing else None) for k, v in s.items()} for s in self.report]
        return {
            "schema": SCHEMA,
            "frame": "world",
            "units": {"length": "m", "angle": "rad"},
            "convention": "pose = gripper2world; columns: closing (x), y = approach x closing, approach (z); "
                          "origin midway between the contacts at the pads' centre; quaternion (w, x, y, z)",
            "grasps": grasps,
            "reason": self.reason,
            "rejected": [{"pose": [_fl(row) for row in T], "opening": _f(o), "score": _f(s), "reason": why}
                         for T, o, s, why in zip(self.rejected.get("grasps2world", [])[:REJECTED_IN_JSON],
                                                 self.rejected.get("openings", []), self.rejected.get("scores", []),
                                                 self.rejected.get("reasons", []))],
            "meta": {
                "input": self.source,
                "version": __version__,
                "seed": self.config.seed,
                "config": self.config.to_dict(),
                "table_plane": self.plane,
                "camera_position": None if self.camera_position_world is None else _fl(self.camera_position_world),
                "warnings": list(self.warnings),
                "stages": stages,
                "seconds_total": _f(self.seconds) if timing else None,
            },
        }

    @classmethod
    def from_dict(cls, data: dict) -> "GraspResult":
        """The result a :meth:`to_dict` document (schema ``normalgrasp.grasps/1``) describes: what
        :class:`normalgrasp.Client` returns from the service's JSON. Numbers carry the document's
        9 decimals; the rejected candidates keep their poses, openings, scores and reasons."""
        from .config import DetectorConfig, apply
        from .errors import InputError

        if not isinstance(data, dict) or data.get("schema") != SCHEMA:
            raise InputError(f"not a {SCHEMA} document (schema: {data.get('schema') if isinstance(data, dict) else None!r})")
        grasps, meta = data["grasps"], data["meta"]

        def column(key, shape, missing=np.nan):
            values = [missing if g[key] is None else g[key] for g in grasps]
            return np.array(values, dtype=float).reshape((len(grasps),) + shape)

        rejected = data.get("rejected", [])
        camera = meta.get("camera_position")
        return cls(
            grasps2world=column("pose", (4, 4)), widths=column("width", ()), openings=column("opening", ()),
            scores=column("score", ()), contacts_world=column("contacts", (2, 3)),
            object_ids=np.array([g["object_id"] for g in grasps], dtype=np.int64), reason=data["reason"],
            report=meta["stages"], config=apply(DetectorConfig(), meta["config"], "meta.config"), source=meta["input"],
            plane=meta["table_plane"], camera_position_world=None if camera is None else np.array(camera, dtype=float),
            rejected={"grasps2world": np.array([r["pose"] for r in rejected], dtype=float).reshape(-1, 4, 4),
                      "openings": np.array([r["opening"] for r in rejected], dtype=float),
                      "scores": np.array([r["score"] for r in rejected], dtype=float),
                      "reasons": [r["reason"] for r in rejected]},
            robustness=column("robustness", ()), robust_scores=column("robust_score", ()),
            guessed_contacts=np.array([g["guessed_contacts"] for g in grasps], dtype=bool),
            friction_cone=column("friction_cone", ()),
            contact_areas=np.array([[np.nan if a is None else a for a in g["contact_areas"]] for g in grasps],
                                   dtype=float).reshape(-1, 2),
            gravity_levers=column("gravity_lever", ()),
            holding=np.array([np.nan if g.get("holding") is None else g["holding"] for g in grasps], dtype=float),
            centre_offsets=np.array([g.get("centre_offset", 0.0) for g in grasps], dtype=float))

    def to_graspnet(self) -> np.ndarray:
        """GraspNet-1Billion ``GraspGroup`` array ``(k, 17)``: score, width, height, depth,
        rotation (row-major, columns approach, closing, approach x closing), translation, object id.
        Translation is our grasp centre; depth is the distance from it to the fingertips along the
        approach; height is the pad height."""
        g = self.config.gripper
        out = np.zeros((len(self), 17))
        out[:, 0] = self.scores
        out[:, 1] = self.widths
        out[:, 2] = g.pad_height
        out[:, 3] = g.fingertip_z
        out[:, 4:13] = graspnet_rotation_from_gripper(self.grasps2world[:, :3, :3]).reshape(-1, 9)
        out[:, 13:16] = self.grasps2world[:, :3, 3]
        out[:, 16] = self.object_ids
        return out

    def table(self) -> str:
        """A short ranked table for the terminal."""
        if not len(self):
            return f"no grasp: {self.reason}"
        confidences = self.confidences
        lines = [f"{'rank':>4} {'score':>6} {'band':<11} {'robust':>6} {'conf':>5} {'width mm':>8} "
                 f"{'x':>8} {'y':>8} {'z':>8}  approach"]
        for r in range(len(self)):
            p, a = self.grasps2world[r, :3, 3], self.grasps2world[r, :3, 2]
            guess = "*" if self.guessed_contacts[r] else " "
            lines.append(f"{r + 1:>4} {self.scores[r]:6.3f} {band(self.scores[r]):<11} {self.robustness[r]:6.2f} "
                         f"{confidences[r]:5.2f} {1000 * self.widths[r]:7.1f}{guess} "
                         f"{p[0]:8.3f} {p[1]:8.3f} {p[2]:8.3f}  ({a[0]:+.2f} {a[1]:+.2f} {a[2]:+.2f})")
        if self.guessed_contacts.any():
            lines.append("* a contact guessed by completion: the width is uncertain")
        return "\n".join(lines)


def _f(v) -> float:
    return round(float(v), 9)


def _fl(a) -> list:
    return [round(float(v), 9) for v in np.ravel(a)]
