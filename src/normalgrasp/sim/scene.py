"""The MuJoCo scene: a table and one object (or several, for clutter), dropped at random stable
poses and settled.

World frame: z up, the table's top face is the plane z = 0. An object's body frame is its
mesh file's frame, so ``object2world`` maps the render mesh's vertices to the world.
Each convex part becomes its own mesh geom (MuJoCo collides a mesh geom as its convex hull):
the ``o convex_N`` groups of the shipped V-HACD OBJ (``collision_parts='vhacd'``, the default) or
a CoACD decomposition of the render mesh (``'coacd'``), which keeps thin walls thin. The
object's mass is the MANIFEST ``mass_kg_approx`` or, when absent, ``default_density`` times the
render mesh volume; MuJoCo's inertia is scaled to that mass.
"""

from __future__ import annotations

import csv
import hashlib
import os
import tempfile
import zipfile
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
REMOVED_PARK = (0.0, 0.0, -1.0)  # m; removed objects float here, below the table, without contacts
MIN_PART_VOLUME = 1e-9  # m^3; smaller V-HACD parts are dropped (degenerate hulls)
COACD_THRESHOLD = 0.01  # CoACD's concavity bound, a share of the mesh's bounding-box diagonal (its default 0.05)
COACD_SEED = 0
COACD_FILLED = 1.5  # 'coacd' re-decomposes an object whose shipped parts fill more than this times its scanned volume
ARENA = "256M"  # MuJoCo's arena for contacts and constraints (the default overflows when hundreds of CoACD parts touch the table)
STANDING_MIN_PROBABILITY = 0.02  # a standing pose is the tallest stable pose at least this probable


@dataclass
class ObjectAsset:
    """One object: its render mesh and collision parts in the object frame (metres), and its mass (kg)."""

    name: str
    render: object  # trimesh.Trimesh
    parts: list  # (n_i, 3) float vertex arrays, one per convex part
    mass: float
    mass_source: str
    parts_source: str = "given"  # 'V-HACD' (the shipped OBJ) or 'CoACD' (the scanned mesh re-decomposed)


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


def cache_dir() -> Path:
    """Where derived data is cached: ``$NORMALGRASP_CACHE``, else ``$XDG_CACHE_HOME/normalgrasp``,
    else ``~/.cache/normalgrasp``."""
    if os.environ.get("NORMALGRASP_CACHE"):
        return Path(os.environ["NORMALGRASP_CACHE"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "normalgrasp"


def coacd_parts(render, source: bytes) -> list:
    """Vertex arrays of the convex parts of CoACD's decomposition of ``render`` (object frame,
    metres), cached under :func:`cache_dir` by the hash of ``source`` (the mesh file's bytes),
    the CoACD version and its settings. CoACD cuts along concave features, so a bowl's or a
    plate's 1-3 mm wall stays a wall; V-HACD's parts fill them to 3.1 and 3.4 times the scanned
    volume (``benchmarks/hull_gap.py``). One to two minutes per shared object, once."""
    coacd = require("coacd", "sim")
    version = getattr(coacd, "__version__", "unknown")
    # CoACD remeshes a mesh it finds not manifold on a 50-cell grid (5 mm cells across the
    # plate, which thickens its 1-3 mm wall to 4 times its volume); a watertight one is cut as is
    preprocess = "off" if render.is_watertight else "auto"
    key = hashlib.sha256(source + f"coacd {version} {COACD_THRESHOLD} {COACD_SEED} {preprocess}".encode()).hexdigest()[:24]
    path = cache_dir() / "coacd" / f"{key}.npz"
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                vertices, counts = np.asarray(z["vertices"], dtype=float), np.asarray(z["counts"], dtype=np.int64)
            if vertices.ndim == 2 and vertices.shape[1] == 3 and counts.min() >= 4 and counts.sum() == len(vertices):
                return np.split(vertices, np.cumsum(counts)[:-1])
        except (OSError, ValueError, KeyError, zipfile.BadZipFile):
            pass  # a damaged cache file is decomposed again and replaced
    if hasattr(coacd, "set_log_level"):
        coacd.set_log_level("error")
    mesh = coacd.Mesh(np.asarray(render.vertices, dtype=float), np.asarray(render.faces, dtype=np.int64))
    found = coacd.run_coacd(mesh, threshold=COACD_THRESHOLD, seed=COACD_SEED, preprocess_mode=preprocess)
    parts = [np.asarray(v, dtype=float) for v, _ in found]
    parts = [p for p in parts if len(p) >= 4]
    if not parts:
        raise InputError("CoACD found no convex part with at least 4 vertices in the scanned mesh")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, vertices=np.concatenate(parts), counts=np.array([len(p) for p in parts]))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return parts


def filled_walls(parts, render) -> bool:
    """True when the convex ``parts`` fill more than :data:`COACD_FILLED` times the volume of
    the watertight ``render`` mesh: thin walls filled in (the shared bowl 3.2, the plate 3.5;
    every other shared object 0.98-1.42, the mug's handle and inside the most)."""
    if not render.is_watertight:
        return False
    return sum(h.volume for h in solid_hulls(parts)) > COACD_FILLED * abs(render.volume)


def load_object(folder, params: SimParams = SimParams(), masses: "dict | None" = None) -> ObjectAsset:
    """An :class:`ObjectAsset` from a YCB folder with ``nontextured.ply`` and ``textured_vhacd.obj``;
    its collision parts are the OBJ's or, with ``params.collision_parts == 'coacd'`` and the
    OBJ's parts filling its thin walls (:func:`filled_walls`), CoACD's."""
    trimesh = require("trimesh", "sim")
    folder = Path(folder)
    render = trimesh.load(folder / "nontextured.ply", process=False)
    parts, parts_source = read_vhacd_parts(folder / "textured_vhacd.obj"), "V-HACD"
    if not parts:
        raise InputError(f"{folder / 'textured_vhacd.obj'}: no convex part with at least 4 vertices")
    if params.collision_parts == "coacd" and filled_walls(parts, render):
        parts, parts_source = coacd_parts(render, (folder / "nontextured.ply").read_bytes()), "CoACD"
    masses = read_masses(folder.parent) if masses is None else masses
    if folder.name in masses:
        mass, source = masses[folder.name], "MANIFEST mass_kg_approx"
    else:
        mass, source = params.default_density * abs(render.convex_hull.volume), f"{params.default_density} kg/m^3 x hull volume"
    return ObjectAsset(folder.name, render, parts, float(mass), source, parts_source)


def _solid_hull(verts):
    """The convex hull (trimesh) of one part's vertices, or None for a flat or degenerate part."""
    trimesh = require("trimesh", "sim")
    try:
        hull = trimesh.convex.convex_hull(verts)
    except Exception:  # qhull refuses flat or degenerate parts
        return None
    return hull if abs(hull.volume) >= MIN_PART_VOLUME else None


def collision_parts(obj: ObjectAsset) -> list:
    """The convex parts MuJoCo collides with (those with a volume), as trimesh hulls, object frame."""
    return solid_hulls(obj.parts)


def solid_hulls(parts) -> list:
    """The convex hulls (trimesh) of the vertex arrays ``parts`` that have a volume."""
    return [h for h in map(_solid_hull, parts) if h is not None]


def seen_surface(obj: ObjectAsset, surface: str = "collision"):
    """The mesh the virtual camera sees, object frame: ``collision``, the union of the convex
    parts the physics collides with (what a real camera sees is the surface the hand touches),
    or ``render``, the scanned mesh (1-2 mm inside the parts, up to 5 mm, on the shared objects).
    A union's ``metadata['hulls']`` holds each part's face planes ``(normals, offsets)`` so that
    surface samples inside another part can be dropped."""
    if surface == "render":
        return obj.render
    if surface != "collision":
        raise InputError(f"sensed surface must be 'collision' or 'render', got {surface!r}")
    cached = getattr(obj, "_collision_surface", None)
    if cached is None:
        trimesh = require("trimesh", "sim")
        hulls = collision_parts(obj)
        if not hulls:
            raise InputError(f"object '{obj.name}': no convex part with a volume")
        cached = trimesh.util.concatenate(hulls)
        cached.metadata["hulls"] = [(h.face_normals, np.sum(h.face_normals * h.triangles[:, 0], axis=1)) for h in hulls]
        obj._collision_surface = cached
    return cached


def outside_other_parts(surface, points: np.ndarray, tolerance: float = 1e-5) -> np.ndarray:
    """True where a point on the union ``surface`` (see :func:`seen_surface`) lies outside every
    part but its own: on the union's outer surface. A mesh without parts keeps every point."""
    keep = np.ones(len(points), dtype=bool)
    for normals, offsets in surface.metadata.get("hulls", ()):
        keep &= np.max(points @ normals.T - offsets, axis=1) > -tolerance
    return keep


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


def random_placement(obj: ObjectAsset, rng: np.random.Generator, standing: bool = False) -> np.ndarray:
    """``object2world (4, 4)``: a stable resting pose (drawn by probability or, with ``standing``,
    the tallest one of probability at least :data:`STANDING_MIN_PROBABILITY`, else the most
    probable), random yaw and position on the table, lifted by DROP_HEIGHT. The shared objects'
    stable-pose lists also hold marginal poses (a can on its rim, a plate on its edge) at
    probabilities below 0.001: the threshold keeps them out of the standing choice."""
    v = np.ascontiguousarray(obj.render.vertices, dtype=float)
    f = np.ascontiguousarray(obj.render.faces, dtype=np.int64)
    transforms, probs = _stable_poses(obj.name, v.tobytes(), f.tobytes(), len(v), len(f))
    if standing:
        heights = np.array([np.ptp(v @ T[:3, :3].T[:, 2]) for T in transforms])
        likely = probs >= STANDING_MIN_PROBABILITY
        pick = np.flatnonzero(likely)[np.argmax(heights[likely])] if likely.any() else int(np.argmax(probs))
    else:
        pick = rng.choice(len(probs), p=probs)
    T = transforms[pick].copy()
    yaw = rng.uniform(0, 2 * np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    T = Rz @ T
    world = v @ T[:3, :3].T + T[:3, 3]
    centre = 0.5 * (world.min(axis=0) + world.max(axis=0))
    T[:2, 3] += rng.uniform(-PLACE_RANGE, PLACE_RANGE, 2) - centre[:2]
    T[2, 3] += DROP_HEIGHT - world[:, 2].min()
    return T


def centre_world(obj: ObjectAsset, object2world: np.ndarray) -> np.ndarray:
    """``(3,)`` world position of the centre of ``obj``'s render-mesh bounding box, m."""
    lo, hi = obj.render.bounds
    return object2world[:3, :3] @ (0.5 * (lo + hi)) + object2world[:3, 3]


def body_names(objects) -> list:
    """MuJoCo body names: ``object`` for one :class:`ObjectAsset`, ``object0`` ... for a list."""
    return ["object"] if isinstance(objects, ObjectAsset) else [f"object{j}" for j in range(len(objects))]


class Scene:
    """A compiled table + objects + hand model and its data.

    ``objects`` is one :class:`ObjectAsset` (the single-object benchmark) or a list of them
    (clutter); ``objs`` is always the list. ``bodies (k,)`` are their body ids,
    ``geom_object (ngeom,)`` maps a geom id to its object's index (-1: table or hand),
    ``object_geoms`` and ``table_geoms`` are geom-id arrays for contact queries, ``present (k,)``
    marks the objects not yet removed; ``object2world(j)`` is object j's current pose.
    ``walls`` are static boxes ``(centre (3,), half sizes (3,))`` in the world frame, m (the box
    a pile is dropped into), geoms ``wall_geoms``, until :meth:`remove_walls`.
    """

    def __init__(self, objects, gripper: GripperGeometry, params: SimParams, walls=()):
        mujoco = require("mujoco", "sim")
        self.objs = [objects] if isinstance(objects, ObjectAsset) else list(objects)
        self.gripper, self.params = gripper, params
        self.model = mujoco.MjModel.from_xml_string(scene_xml(objects, gripper, params, walls))
        B, G = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM
        self.bodies = np.array([mujoco.mj_name2id(self.model, B, name) for name in body_names(objects)])
        self.geom_object = np.full(self.model.ngeom, -1)
        for j, (body, obj) in enumerate(zip(self.bodies, self.objs)):
            self.model.body_inertia[body] *= obj.mass / self.model.body_mass[body]
            self.model.body_mass[body] = obj.mass
            self.geom_object[self.model.geom_bodyid == body] = j
        self.object_geoms = np.flatnonzero(self.geom_object >= 0)
        self.table_geoms = np.array([mujoco.mj_name2id(self.model, G, "table")])
        self.wall_geoms = np.array([mujoco.mj_name2id(self.model, G, f"wall{i}") for i in range(len(walls))], dtype=int)
        self.qadrs = self.model.jnt_qposadr[self.model.body_jntadr[self.bodies]]
        self.present = np.ones(len(self.objs), bool)
        self.data = mujoco.MjData(self.model)
        self.hand = Hand(self.model, gripper)
        self._mujoco = mujoco
        self.settled_state = None

    def geoms_of(self, j: int) -> np.ndarray:
        """Geom ids of object ``j``."""
        return np.flatnonzero(self.geom_object == j)

    def describe(self, geom: int) -> str:
        """What a geom belongs to, for messages: ``table``, ``object`` (one object) or the object's name."""
        if geom in self.table_geoms:
            return "table"
        return "object" if len(self.objs) == 1 else self.objs[self.geom_object[geom]].name

    def object2world(self, j: int = 0) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[self.bodies[j]].reshape(3, 3)
        T[:3, 3] = self.data.xpos[self.bodies[j]]
        return T

    def objects2world(self) -> np.ndarray:
        """``(k, 4, 4)`` current poses of all objects (removed ones included, parked)."""
        return np.array([self.object2world(j) for j in range(len(self.objs))])

    def unstable(self) -> bool:
        """True when MuJoCo flagged a NaN/inf/huge state since the last reset (it then resets the
        data), or ran out of arena for contacts or constraints (it then drops them)."""
        w = self._mujoco.mjtWarning
        return any(self.data.warning[k].number > 0 for k in (w.mjWARN_BADQPOS, w.mjWARN_BADQVEL, w.mjWARN_BADQACC,
                                                              w.mjWARN_CONTACTFULL, w.mjWARN_CNSTRFULL))

    def steps(self, seconds: float) -> int:
        """Time steps in ``seconds`` (at least one)."""
        return max(1, int(round(seconds / self.params.timestep)))

    def step(self, seconds: float) -> None:
        self._mujoco.mj_step(self.model, self.data, nstep=self.steps(seconds))

    def drop(self, object2world: np.ndarray) -> np.ndarray:
        """Place the objects at ``object2world`` ((4, 4) for one object, (k, 4, 4) for k), let them
        settle (:meth:`settle`). Returns the settled poses, same shape."""
        mujoco = self._mujoco
        mujoco.mj_resetData(self.model, self.data)
        for j, T in enumerate(np.reshape(object2world, (-1, 4, 4))):
            self._set_pose(j, T)
        mujoco.mj_forward(self.model, self.data)
        self.settle()
        return self.objects2world().reshape(np.shape(object2world))

    def settle(self) -> None:
        """Step ``settle_time``, stop every body and remember the state for :meth:`reset`."""
        self.step(self.params.settle_time)
        self.data.qvel[:] = 0
        self._mujoco.mj_forward(self.model, self.data)
        self.settled_state = (self.data.qpos.copy(), self.data.qvel.copy())

    def reset(self) -> None:
        """Back to the settled objects with the hand parked."""
        mujoco = self._mujoco
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:], self.data.qvel[:] = self.settled_state
        mujoco.mj_forward(self.model, self.data)

    def remove(self, j: int) -> None:
        """Take object ``j`` out of the simulation: its geoms stop colliding, gravity compensation
        holds it still at :data:`REMOVED_PARK`. Call :meth:`settle` afterwards to keep the state."""
        g = self.geoms_of(j)
        self.model.geom_contype[g] = 0
        self.model.geom_conaffinity[g] = 0
        self.model.body_gravcomp[self.bodies[j]] = 1.0
        park = np.eye(4)
        park[:3, 3] = REMOVED_PARK
        self._set_pose(j, park)
        self.present[j] = False
        self._mujoco.mj_forward(self.model, self.data)

    def remove_walls(self) -> None:
        """The walls stop colliding (and stay in the model). Call :meth:`settle` afterwards."""
        self.model.geom_contype[self.wall_geoms] = 0
        self.model.geom_conaffinity[self.wall_geoms] = 0

    def place(self, j, object2world: np.ndarray) -> np.ndarray:
        """Put object ``j`` (an index, or a sequence of them) at ``object2world`` ((4, 4), or
        (n, 4, 4)) at rest, without stepping; returns the indices of the other objects they then
        touch or penetrate (MuJoCo contacts)."""
        js = np.atleast_1d(j)
        for i, T in zip(js, np.reshape(object2world, (-1, 4, 4))):
            self._set_pose(int(i), T)
        self._mujoco.mj_forward(self.model, self.data)
        pairs = self.geom_object[np.reshape(self.data.contact.geom, (-1, 2)).T]  # (2, ncon) object indices, -1 none
        mine = np.isin(pairs, js).any(axis=0)
        others = pairs[:, mine].ravel()
        return np.unique(others[(others >= 0) & ~np.isin(others, js)])

    def _set_pose(self, j: int, object2world: np.ndarray) -> None:
        quat = np.zeros(4)
        self._mujoco.mju_mat2Quat(quat, np.ascontiguousarray(object2world[:3, :3]).ravel())
        q = self.qadrs[j]
        self.data.qpos[q:q + 3] = object2world[:3, 3]
        self.data.qpos[q + 3:q + 7] = quat
        dof = self.model.jnt_dofadr[self.model.body_jntadr[self.bodies[j]]]
        self.data.qvel[dof:dof + 6] = 0


def object_xml(obj: ObjectAsset, body: str, mesh_prefix: str, params: SimParams) -> tuple:
    """MJCF ``(mesh assets, body)`` of ``obj`` as the free body ``body``, one mesh geom
    ``{body}_part{i}`` (mesh ``{mesh_prefix}part{i}``) per convex part with a volume."""
    p = params
    assets, geoms = [], []
    for i, verts in enumerate(obj.parts):
        if _solid_hull(verts) is None:
            continue
        assets.append(f'<mesh name="{mesh_prefix}part{i}" vertex="{" ".join(f"{x:.7g}" for x in verts.ravel())}" inertia="convex"/>')
        geoms.append(f'<geom name="{body}_part{i}" type="mesh" mesh="{mesh_prefix}part{i}" density="1000" '
                     f'friction="{p.object_friction} {p.torsional_friction} {p.rolling_friction}" rgba="0.2 0.6 0.9 1"/>')
    if not geoms:
        raise InputError(f"object '{obj.name}': no convex part with a volume")
    return "".join(assets), f'<body name="{body}"><freejoint name="{body}"/>{"".join(geoms)}</body>'


def scene_xml(objects, gripper: GripperGeometry, params: SimParams, walls=()) -> str:
    """The MJCF text of the scene; ``objects`` is one :class:`ObjectAsset` or a list (see
    :func:`body_names`); ``walls`` as for :class:`Scene`."""
    p = params
    objs = [objects] if isinstance(objects, ObjectAsset) else objects
    names = body_names(objects)
    prefixes = [""] if isinstance(objects, ObjectAsset) else [f"{name}_" for name in names]
    assets, bodies = zip(*(object_xml(o, name, prefix, p) for o, name, prefix in zip(objs, names, prefixes)))
    h = hand_xml(gripper, p)
    t = TABLE_HALF
    wall_xml = [f'<geom name="wall{i}" type="box" pos="{" ".join(f"{v:.6g}" for v in c)}" '
                f'size="{" ".join(f"{v:.6g}" for v in half)}" friction="{p.table_friction} {p.torsional_friction} '
                f'{p.rolling_friction}" rgba="0.6 0.6 0.6 0.3"/>' for i, (c, half) in enumerate(walls)]
    return f"""<mujoco model="normalgrasp-sim">
<compiler angle="radian" autolimits="true"/>
<size memory="{ARENA}"/>
<option timestep="{p.timestep}" integrator="{p.integrator}" solver="{p.solver}" iterations="{p.iterations}"
 cone="{p.cone}" impratio="{p.impratio}" noslip_iterations="{p.noslip_iterations}" gravity="0 0 -9.81"><flag multiccd="enable"/></option>
<asset>{''.join(assets)}</asset>
<worldbody>
<geom name="table" type="box" pos="0 0 {-t[2]}" size="{t[0]} {t[1]} {t[2]}"
 friction="{p.table_friction} {p.torsional_friction} {p.rolling_friction}" rgba="0.8 0.7 0.6 1"/>
{''.join(wall_xml)}
{''.join(bodies)}
{h['worldbody']}
</worldbody>
<equality>{h['equality']}</equality>
<tendon>{h['tendon']}</tendon>
<actuator>{h['actuator']}</actuator>
</mujoco>"""
