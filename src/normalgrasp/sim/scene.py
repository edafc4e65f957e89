"""The MuJoCo scene: a table and one object, dropped at a random stable pose and settled.

World frame: z up, the table's top face is the plane z = 0. The object's body frame is its
mesh file's frame, so ``object2world`` maps the render mesh's vertices to the world.
Each ``o convex_N`` part of the V-HACD OBJ becomes its own mesh geom (MuJoCo collides a mesh
geom as its convex hull). The object's mass is the MANIFEST ``mass_kg_approx`` or, when absent,
``default_density`` times the render mesh volume; MuJoCo's inertia is scaled to that mass.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..errors import InputError, require
from ..gripper import GripperGeometry
from .hand import Hand, hand_xml
from .params import SimParams

TABLE_HALF = (0.5, 0.5, 0.025)
PLACE_RANGE = 0.05  # object centre drawn uniformly in [-0.05, 0.05]^2 m around the table centre
DROP_HEIGHT = 0.005  # the lowest point starts this high above the table, m
MIN_PART_VOLUME = 1e-9  # m^3; smaller V-HACD parts are dropped (degenerate hulls)


@dataclass
class ObjectAsset:
    """One object: its render mesh and collision parts in the object frame (metres), and its mass (kg)."""

    name: str
    render: object  # trimesh.Trimesh
    parts: list  # (n_i, 3) float vertex arrays, one per convex part
    mass: float
    mass_source: str


def list_objects(objects_dir) -> list:
    """The object folders under ``objects_dir`` that hold both meshes, sorted by name."""
    root = Path(objects_dir)
    if not root.is_dir():
        raise InputError(f"objects directory '{root}' not found; pass --objects DIR (a folder of YCB object folders)")
    found = sorted(p for p in root.iterdir() if (p / "nontextured.ply").is_file() and (p / "textured_vhacd.obj").is_file())
    if not found:
        raise InputError(f"objects directory '{root}' holds no object folder with nontextured.ply and textured_vhacd.obj")
    return found


def read_masses(objects_dir) -> dict:
    """``name -> mass kg`` from ``MANIFEST.csv`` (column ``mass_kg_approx``), empty when absent."""
    path = Path(objects_dir) / "MANIFEST.csv"
    if not path.is_file():
        return {}
    out = {}
    with path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            try:
                out[row["name"]] = float(row.get("mass_kg_approx", ""))
            except (TypeError, ValueError):
                continue
    return out


def read_vhacd_parts(path) -> list:
    """Vertex arrays of each ``o`` group of a V-HACD OBJ file, object frame, metres."""
    parts, current = [], None
    for line in Path(path).read_text().splitlines():
        if line.startswith("o "):
            current = []
            parts.append(current)
        elif line.startswith("v "):
            if current is None:
                current = []
                parts.append(current)
            current.append([float(v) for v in line.split()[1:4]])
    return [np.asarray(p) for p in parts if len(p) >= 4]


def load_object(folder, params: SimParams = SimParams(), masses: "dict | None" = None) -> ObjectAsset:
    """An :class:`ObjectAsset` from a YCB folder with ``nontextured.ply`` and ``textured_vhacd.obj``."""
    trimesh = require("trimesh", "sim")
    folder = Path(folder)
    render = trimesh.load(folder / "nontextured.ply", process=False)
    parts = read_vhacd_parts(folder / "textured_vhacd.obj")
    if not parts:
        raise InputError(f"{folder / 'textured_vhacd.obj'}: no convex part with at least 4 vertices")
    masses = read_masses(folder.parent) if masses is None else masses
    if folder.name in masses:
        mass, source = masses[folder.name], "MANIFEST mass_kg_approx"
    else:
        mass, source = params.default_density * abs(render.convex_hull.volume), f"{params.default_density} kg/m^3 x hull volume"
    return ObjectAsset(folder.name, render, parts, float(mass), source)


def box_object(extents, mass: float, name: str = "box") -> ObjectAsset:
    """A box object of ``extents (3,)`` m and ``mass`` kg, resting on its base (z from 0 to extents[2])."""
    trimesh = require("trimesh", "sim")
    box = trimesh.creation.box(extents=extents)
    box.apply_translation([0, 0, 0.5 * extents[2]])
    return ObjectAsset(name, box, [np.asarray(box.vertices)], float(mass), "given")


@lru_cache(maxsize=64)
def _stable_poses(key: str, vertices_bytes: bytes, faces_bytes: bytes, nv: int, nf: int):
    trimesh = require("trimesh", "sim")
    mesh = trimesh.Trimesh(np.frombuffer(vertices_bytes).reshape(nv, 3), np.frombuffer(faces_bytes, np.int64).reshape(nf, 3),
                           process=False)
    transforms, probs = mesh.convex_hull.compute_stable_poses()
    return transforms, probs / probs.sum()


def random_placement(obj: ObjectAsset, rng: np.random.Generator) -> np.ndarray:
    """``object2world (4, 4)``: a stable resting pose (drawn by probability), random yaw and
    position on the table, lifted by DROP_HEIGHT."""
    v = np.ascontiguousarray(obj.render.vertices, dtype=float)
    f = np.ascontiguousarray(obj.render.faces, dtype=np.int64)
    transforms, probs = _stable_poses(obj.name, v.tobytes(), f.tobytes(), len(v), len(f))
    T = transforms[rng.choice(len(probs), p=probs)].copy()
    yaw = rng.uniform(0, 2 * np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    T = Rz @ T
    world = v @ T[:3, :3].T + T[:3, 3]
    centre = 0.5 * (world.min(axis=0) + world.max(axis=0))
    T[:2, 3] += rng.uniform(-PLACE_RANGE, PLACE_RANGE, 2) - centre[:2]
    T[2, 3] += DROP_HEIGHT - world[:, 2].min()
    return T


class Scene:
    """A compiled table + object + hand model and its data.

    ``object_geoms`` and ``table_geoms`` are geom-id arrays for contact queries;
    ``object2world()`` is the object's current pose.
    """

    def __init__(self, obj: ObjectAsset, gripper: GripperGeometry, params: SimParams):
        mujoco = require("mujoco", "sim")
        self.obj, self.gripper, self.params = obj, gripper, params
        self.model = mujoco.MjModel.from_xml_string(scene_xml(obj, gripper, params))
        B, G = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM
        self.body = mujoco.mj_name2id(self.model, B, "object")
        self.model.body_inertia[self.body] *= obj.mass / self.model.body_mass[self.body]
        self.model.body_mass[self.body] = obj.mass
        self.object_geoms = np.flatnonzero(self.model.geom_bodyid == self.body)
        self.table_geoms = np.array([mujoco.mj_name2id(self.model, G, "table")])
        self.qadr = self.model.jnt_qposadr[self.model.body_jntadr[self.body]]
        self.data = mujoco.MjData(self.model)
        self.hand = Hand(self.model, gripper)
        self._mujoco = mujoco
        self.settled_state = None

    def object2world(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[self.body].reshape(3, 3)
        T[:3, 3] = self.data.xpos[self.body]
        return T

    def unstable(self) -> bool:
        """True when MuJoCo flagged a NaN/inf/huge state since the last reset (it then resets the data)."""
        w = self._mujoco.mjtWarning
        return any(self.data.warning[k].number > 0 for k in (w.mjWARN_BADQPOS, w.mjWARN_BADQVEL, w.mjWARN_BADQACC))

    def step(self, seconds: float) -> None:
        n = max(1, int(round(seconds / self.params.timestep)))
        self._mujoco.mj_step(self.model, self.data, nstep=n)

    def drop(self, object2world: np.ndarray) -> np.ndarray:
        """Place the object at ``object2world``, let it settle for ``settle_time`` and remember the
        settled state for :meth:`reset`. Returns the settled ``object2world``."""
        mujoco = self._mujoco
        mujoco.mj_resetData(self.model, self.data)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(object2world[:3, :3]).ravel())
        self.data.qpos[self.qadr:self.qadr + 3] = object2world[:3, 3]
        self.data.qpos[self.qadr + 3:self.qadr + 7] = quat
        mujoco.mj_forward(self.model, self.data)
        self.step(self.params.settle_time)
        self.data.qvel[:] = 0
        mujoco.mj_forward(self.model, self.data)
        self.settled_state = (self.data.qpos.copy(), self.data.qvel.copy())
        return self.object2world()

    def reset(self) -> None:
        """Back to the settled object with the hand parked."""
        mujoco = self._mujoco
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:], self.data.qvel[:] = self.settled_state
        mujoco.mj_forward(self.model, self.data)


def scene_xml(obj: ObjectAsset, gripper: GripperGeometry, params: SimParams) -> str:
    """The MJCF text of the scene."""
    trimesh = require("trimesh", "sim")
    p = params
    assets, geoms = [], []
    for i, verts in enumerate(obj.parts):
        try:
            if abs(trimesh.convex.convex_hull(verts).volume) < MIN_PART_VOLUME:
                continue
        except Exception:  # qhull refuses flat or degenerate parts
            continue
        assets.append(f'<mesh name="part{i}" vertex="{" ".join(f"{x:.7g}" for x in verts.ravel())}" inertia="convex"/>')
        geoms.append(f'<geom name="object_part{i}" type="mesh" mesh="part{i}" density="1000" '
                     f'friction="{p.object_friction} {p.torsional_friction} {p.rolling_friction}" rgba="0.2 0.6 0.9 1"/>')
    if not geoms:
        raise InputError(f"object '{obj.name}': no convex part with a volume")
    h = hand_xml(gripper, p)
    t = TABLE_HALF
    return f"""<mujoco model="normalgrasp-sim">
<compiler angle="radian" autolimits="true"/>
<option timestep="{p.timestep}" integrator="{p.integrator}" solver="{p.solver}" iterations="{p.iterations}"
 cone="{p.cone}" impratio="{p.impratio}" noslip_iterations="{p.noslip_iterations}" gravity="0 0 -9.81"><flag multiccd="enable"/></option>
<asset>{''.join(assets)}</asset>
<worldbody>
<geom name="table" type="box" pos="0 0 {-t[2]}" size="{t[0]} {t[1]} {t[2]}"
 friction="{p.table_friction} {p.torsional_friction} {p.rolling_friction}" rgba="0.8 0.7 0.6 1"/>
<body name="object"><freejoint name="object"/>{''.join(geoms)}</body>
{h['worldbody']}
</worldbody>
<equality>{h['equality']}</equality>
<tendon>{h['tendon']}</tendon>
<actuator>{h['actuator']}</actuator>
</mujoco>"""
