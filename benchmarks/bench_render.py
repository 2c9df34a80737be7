"""Trial images per second: this renderer against pyrender, and end to end.

Both renderers draw the same ~20k-face mesh (the default embryo, subdivided once) at
512x512 with 4x multisampling and one directional light, each in its own process so that
their EGL contexts never meet. Then end-to-end throughput: render + PNG (compression level 1)
+ sha256 per image, with 1 and 2 worker processes, set up as ``embryo render`` sets them up
(their share of llvmpipe threads, see :func:`toolkit.parallel.worker_setup`). Prints images/s
and the ratios; goals on a 2-core machine without GPU: >= 1.5x pyrender, >= 25 images/s end
to end on 2 cores.

Run: ``.venv/bin/python benchmarks/bench_render.py [--images N]``
"""

from __future__ import annotations

import argparse
import hashlib
import multiprocessing
import os
import time

import numpy as np

SIZE = 512


def test_mesh() -> tuple[np.ndarray, np.ndarray]:
    """The default embryo, each triangle split in four: about 22k faces."""
    import trimesh

    from toolkit.morphogenesis import grow

    mesh = grow(rng=0).mesh
    v, f = trimesh.remesh.subdivide(np.array(mesh.vertices), np.array(mesh.faces))
    return np.asarray(v), np.asarray(f)


def ours(args: tuple[np.ndarray, np.ndarray, int, bool]) -> float:
    """Images per second of this renderer (after one warm-up image)."""
    vertices, faces, count, end_to_end = args
    from toolkit.mesh import Mesh
    from toolkit.rendering.renderer import Renderer
    from toolkit.rendering.scene import Scene

    mesh, scene = Mesh(vertices, faces), Scene(width=SIZE, height=SIZE, samples=4)
    with Renderer() as renderer:
        renderer.render(mesh, scene)
        start = time.perf_counter()
        for _ in range(count):
            image = renderer.render(mesh, scene)
            if end_to_end:
                hashlib.sha256(image.png(compress_level=1)).hexdigest()
        return count / (time.perf_counter() - start)


def peer(args: tuple[np.ndarray, np.ndarray, int]) -> float:
    """Images per second of pyrender's offscreen EGL renderer on the same mesh and size."""
    os.environ["PYOPENGL_PLATFORM"] = "egl"
    vertices, faces, count = args
    import pyrender
    import trimesh

    tm = trimesh.Trimesh(vertices, faces, process=False)
    scene = pyrender.Scene(ambient_light=[0.22, 0.22, 0.22], bg_color=[0.5, 0.5, 0.5, 1.0])
    radius = float(np.linalg.norm(tm.vertices - tm.bounds.mean(axis=0), axis=1).max())
    scene.add(pyrender.Mesh.from_trimesh(tm, smooth=True), pose=_centre(tm, radius))
    pose = np.eye(4)
    pose[2, 3] = 4.0
    scene.add(pyrender.PerspectiveCamera(yfov=np.radians(30.0)), pose=pose)
    scene.add(pyrender.DirectionalLight(intensity=3.0), pose=pose)
    renderer = pyrender.OffscreenRenderer(SIZE, SIZE)
    renderer.render(scene)
    start = time.perf_counter()
    for _ in range(count):
        renderer.render(scene)
    rate = count / (time.perf_counter() - start)
    renderer.delete()
    return rate


def _centre(tm: object, radius: float) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] /= radius
    pose[:3, 3] = -np.asarray(tm.bounds).mean(axis=0) / radius  # type: ignore[attr-defined]
    return pose


def end_to_end(vertices: np.ndarray, faces: np.ndarray, count: int, jobs: int) -> float:
    """Images per second over ``jobs`` spawned processes, each rendering its share."""
    context = multiprocessing.get_context("spawn")
    share = count // jobs
    from toolkit.parallel import worker_setup

    with context.Pool(jobs, initializer=worker_setup, initargs=(jobs,)) as pool:
        pool.map(_warm, range(jobs))
        start = time.perf_counter()
        pool.map(ours, [(vertices, faces, share, True)] * jobs)
        return share * jobs / (time.perf_counter() - start)


def _warm(_: int) -> None:
    from toolkit.rendering.context import gl_context

    gl_context()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=40)
    args = parser.parse_args()
    vertices, faces = test_mesh()
    context = multiprocessing.get_context("spawn")
    with context.Pool(1) as pool:
        our_rate = pool.apply(ours, ((vertices, faces, args.images, False),))
    with context.Pool(1) as pool:
        peer_rate = pool.apply(peer, ((vertices, faces, args.images),))
    one = end_to_end(vertices, faces, args.images, 1)
    two = end_to_end(vertices, faces, args.images, 2)

    from toolkit.rendering.context import describe

    with context.Pool(1) as pool:
        gl = pool.apply(describe)
    print(f"mesh: {len(faces)} faces, {SIZE}x{SIZE}, 4x MSAA, {args.images} images; "
          f"{gl['GL_RENDERER']}")
    print(f"this renderer      {our_rate:7.1f} images/s")
    print(f"pyrender (EGL)     {peer_rate:7.1f} images/s")
    print(f"ratio ours/pyrender = {our_rate / peer_rate:.2f}   (goal >= 1.5)")
    print(f"end to end (render + PNG + sha256), 1 process  {one:7.1f} images/s")
    print(f"end to end (render + PNG + sha256), 2 processes {two:7.1f} images/s   "
          f"(goal >= 25 on 2 cores)")


if __name__ == "__main__":
    main()
