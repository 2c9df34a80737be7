"""``embryo render``: trial images of meshes, with masks, provenance and a contact sheet."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from toolkit.cli.usage import examples
from toolkit.errors import InputError
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "render", help="render meshes as trial images (moderngl, headless)",
        description="Render each MESH into OUT/<name>.png with its object mask "
                    "OUT/<name>-mask.png and provenance OUT/<name>.json. Settings come from "
                    "--scene SCENE.toml (if given), then the options below.")
    p.epilog = examples(
        "embryo render batch/*.obj --out images/ --sheet",
        "embryo render e.obj --out img/ --size-deg 6 --monitor 1920 53 57",
        "embryo render e.obj --out img/ --scene stimuli/scenes/example.toml")
    p.add_argument("meshes", nargs="+", type=Path, metavar="MESH")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--scene", type=Path, help="scene TOML file (see toolkit.rendering.scene)")
    g = p.add_argument_group("image")
    g.add_argument("--width", type=int)
    g.add_argument("--height", type=int)
    g.add_argument("--samples", type=int, help="multisample anti-aliasing samples (0: off)")
    g = p.add_argument_group("viewpoint and size")
    for name in ("azimuth", "elevation", "roll", "distance", "fov"):
        g.add_argument(f"--{name}", type=float)
    size = g.add_mutually_exclusive_group()
    size.add_argument("--size-px", type=float, help="largest extent of the object, pixels")
    size.add_argument("--size-deg", type=float, help="largest extent, degrees of visual angle")
    size.add_argument("--fill", type=float, help="largest extent, fraction of the image")
    size.add_argument("--px-per-unit", type=float,
                   help="a world scale instead: pixels per unit of the mesh's coordinates, so "
                        "that larger meshes make larger images")
    g.add_argument("--monitor", type=float, nargs=3, metavar=("WIDTH_PX", "WIDTH_CM", "DIST_CM"),
                   help="display for --size-deg")
    g.add_argument("--position", type=float, nargs=2, metavar=("X", "Y"),
                   help="object centre in [-1, 1] (0 0: image centre)")
    g = p.add_argument_group("surface and background")
    g.add_argument("--material", choices=("solid", "noise", "marble", "leafy", "image"))
    g.add_argument("--color", type=int, nargs=3, metavar=("R", "G", "B"))
    g.add_argument("--texture", type=str, help="image file for --material image")
    g.add_argument("--tile", type=float, help="texture repeat, pixels")
    g.add_argument("--background",
                   choices=("solid", "noise", "marble", "leafy", "image", "transparent"))
    g.add_argument("--bg-color", type=int, nargs=3, metavar=("R", "G", "B"))
    g.add_argument("--bg-image", type=str, help="image file for --background image")
    g.add_argument("--camouflage", choices=("noise", "marble", "leafy"),
                   help="object and background share this texture (Figure 2B)")
    g.add_argument("--distractors", type=int, help="distractor objects (camouflage clutter)")
    g.add_argument("--seed", type=int, help="seed of textures and distractors")
    p.add_argument("--jobs", type=int, default=None, help="worker processes")
    p.add_argument("--sheet", action="store_true", help="also write OUT/contact-sheet.png")
    p.set_defaults(run=run)


def scene_from_args(args: argparse.Namespace) -> Any:
    """The scene: the TOML file's (or the default), with the command-line options applied."""
    from toolkit.rendering.scene import Scene, Size, camouflage

    scene = Scene.from_toml(args.scene) if args.scene else Scene()
    data = scene.to_dict()
    for key in ("width", "height", "samples"):
        if getattr(args, key) is not None:
            data[key] = getattr(args, key)
    for key in ("azimuth", "elevation", "roll", "distance", "fov"):
        if getattr(args, key) is not None:
            data["view"][key] = getattr(args, key)
    # Each size option replaces whatever size the scene file sets (one of them at most).
    unset = dict.fromkeys(Size.EXTENTS + Size.SCALES, 0.0)
    for option, key in (("size_px", "pixels"), ("size_deg", "degrees"), ("fill", "fill"),
                        ("px_per_unit", "pixels_per_unit")):
        if getattr(args, option) is not None:
            data["size"].update(unset, **{key: getattr(args, option)})
    if args.monitor is not None:
        width_px, width_cm, distance_cm = args.monitor
        data["size"]["monitor"] = {"width_px": int(width_px), "width_cm": width_cm,
                                   "distance_cm": distance_cm}
    if args.position is not None:
        data["position"] = list(args.position)
    material, background = data["material"], data["background"]
    for target, key, value in (
        (material, "kind", args.material), (material, "color", args.color),
        (material, "image", args.texture), (material, "tile", args.tile),
        (material, "seed", args.seed), (background, "kind", args.background),
        (background, "color", args.bg_color), (background, "image", args.bg_image),
        (background, "tile", args.tile), (background, "seed", args.seed),
    ):
        if value is not None:
            target[key] = list(value) if isinstance(value, (list, tuple)) else value
    if args.texture and args.material is None:
        material["kind"] = "image"
    if args.bg_image and args.background is None:
        background["kind"] = "image"
    if args.distractors is not None:
        data["distractors"].update(count=args.distractors)
    if args.seed is not None:
        data["distractors"].update(seed=args.seed)
    scene = Scene.from_dict(data)
    if args.camouflage:
        scene = camouflage(scene, args.camouflage, seed=args.seed or 0,
                           tile=args.tile or material["tile"],
                           distractors=args.distractors or 0)
    for part in (scene.material, scene.background):
        if part.kind == "image" and not Path(part.image).is_file():
            raise InputError(f"texture file not found: {part.image}")
    return scene


@dataclass(frozen=True)
class Job:
    """One image to render: everything a worker process needs."""

    mesh: Path
    out: Path
    scene: Any


def render_job(job: Job) -> tuple[str, str]:
    """Render one mesh and write its image, mask and sidecar (runs in a worker process)."""
    from toolkit.io import read_mesh, sha256_of, write_sidecar
    from toolkit.rendering.context import describe
    from toolkit.rendering.renderer import render

    mesh = read_mesh(job.mesh)
    try:
        result = render(mesh, job.scene)
    except InputError as exc:
        raise InputError(f"{job.mesh}: {exc}") from None
    stem = job.mesh.stem
    image = job.out / f"{stem}.png"
    digest = result.save(image, job.out / f"{stem}-mask.png")
    write_sidecar(image, {"mesh": str(job.mesh), "mesh_sha256": sha256_of(job.mesh),
                          "mask": f"{stem}-mask.png", "scene": job.scene.to_dict(),
                          "opengl": describe()})
    return stem, digest


def _outputs(meshes: list[Path], sheet: bool) -> dict[str, Path]:
    """Every file name the render writes, with the mesh it comes from; two meshes whose
    outputs share a name (``x.obj`` and ``x-mask.obj``) are refused."""
    names: dict[str, Path] = {}
    for mesh in meshes:
        if not mesh.is_file():
            raise InputError(f"mesh file not found: {mesh}")
        for name in (f"{mesh.stem}.png", f"{mesh.stem}-mask.png", f"{mesh.stem}.json"):
            if name in names:
                raise InputError(f"{names[name]} and {mesh} would both be written as {name}; "
                                 "expected meshes whose names give distinct outputs")
            names[name] = mesh
    if sheet and "contact-sheet.png" in names:
        raise InputError(f"{names['contact-sheet.png']} would be written as contact-sheet.png, "
                         "the name of the --sheet; expected another mesh name")
    return names


def run(args: argparse.Namespace) -> int:
    from toolkit.io import folder_out, read_mesh, staged
    from toolkit.parallel import map_processes

    _outputs(args.meshes, args.sheet)
    folder_out(args.out)
    scene = scene_from_args(args)
    for mesh in args.meshes:  # refuse a bad batch before any image is rendered
        read_mesh(mesh)
    with staged(args.out, inputs=args.meshes) as stage:
        jobs = [Job(mesh, stage, scene) for mesh in args.meshes]
        done = map_processes(render_job, jobs, args.jobs, label="rendering")
        if args.sheet:
            write_sheet(stage, [stem for stem, _ in done])
    say(f"{args.out}: {len(done)} image{'' if len(done) == 1 else 's'}")
    return 0


def write_sheet(out: Path, stems: list[str]) -> Path:
    """OUT/contact-sheet.png: the rendered images in a labelled grid."""
    from PIL import Image

    from toolkit.contactsheet import contact_sheet
    from toolkit.io import atomic_path

    images = []
    for stem in stems:
        with Image.open(out / f"{stem}.png") as img:
            images.append(img.convert("RGB").copy())
    cell = 256
    images = [img.resize((cell, max(1, round(cell * img.height / img.width))))
              for img in images]
    sheet = contact_sheet(images, stems)
    path = out / "contact-sheet.png"
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")
    return path
