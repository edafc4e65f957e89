"""How far the collision parts stand out of the render mesh, per shared YCB object.

    python benchmarks/hull_gap.py [--objects ../shared/data/ycb] [--collision-parts vhacd|coacd]

Samples the outer surface of the union of each object's V-HACD parts (the parts MuJoCo
collides with) and prints the share of it outside the scanned render mesh and how far out it
lies (median, 90th percentile, maximum, mm). A camera that saw the render mesh would plan
against a surface 1-2 mm inside the one the hand meets: why `normalgrasp sim` senses the parts
(`--surface collision`, the default). The last column is the volume the parts fill over the
render mesh's (Monte Carlo, 200,000 points in the bounding box): V-HACD fills thin walls (the
plate's, the bowl's) to several times their thickness; ``--collision-parts coacd`` measures
CoACD's decomposition of the scanned mesh instead (``normalgrasp sim --collision-parts coacd``).
"""

import argparse
import sys

import numpy as np

from normalgrasp.sim.params import COLLISION_PARTS, SimParams
from normalgrasp.sim.scene import list_objects, load_object, outside_other_parts, seen_surface


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", default="../shared/data/ycb")
    parser.add_argument("--collision-parts", choices=COLLISION_PARTS, default="vhacd")
    args = parser.parse_args(argv)
    import open3d as o3d
    import trimesh

    print("| object | parts | outer surface outside the render mesh | median mm | p90 mm | max mm | solid / render volume |")
    print("|---|---|---|---|---|---|---|")
    for folder in list_objects(args.objects):
        obj = load_object(folder, SimParams(collision_parts=args.collision_parts))
        union = seen_surface(obj, "collision")
        samples, _ = trimesh.sample.sample_surface(union, 20_000, seed=0)
        samples = np.asarray(samples)[outside_other_parts(union, np.asarray(samples))]
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(np.asarray(obj.render.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(obj.render.faces, np.uint32)))
        signed = scene.compute_signed_distance(o3d.core.Tensor(samples.astype(np.float32))).numpy()
        out = 1000 * signed[signed > 0]
        lo, hi = union.bounds
        probes = np.random.default_rng(0).uniform(lo, hi, (200_000, 3))
        in_parts = np.zeros(len(probes), bool)
        for normals, offsets in union.metadata["hulls"]:
            in_parts |= np.max(probes @ normals.T - offsets, axis=1) < 0
        in_render = scene.compute_signed_distance(o3d.core.Tensor(probes.astype(np.float32))).numpy() < 0
        print(f"| {obj.name} | {len(union.metadata['hulls'])} | {len(out) / len(signed):.0%} | "
              f"{np.median(out):.1f} | {np.percentile(out, 90):.1f} | {out.max():.1f} | "
              f"{in_parts.sum() / max(1, in_render.sum()):.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
