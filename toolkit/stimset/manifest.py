"""The manifest of a stimulus set: every file with its sha256, every seed, and the recipe.

A stimulus set is a folder::

    manifest.json            this module's record of everything below
    meshes/<exemplar>.obj    one mesh per exemplar
    images/<stimulus>.png    one trial image per stimulus (an exemplar seen in one way)
    masks/<stimulus>.png     the object's coverage in that image
    clean/<stimulus>.png     camouflaged sets only: the same view without camouflage
    sheets/<category>.png    a contact sheet per category
    assignments/             per-participant assignments (:mod:`toolkit.stimset.counterbalance`)

``manifest.json`` holds no time stamp, so the same recipe and seed give the same bytes; its
own sha256 identifies the set (participant data and assignments record it). Like a pooch
registry, :func:`verify` recomputes every hash and names each file that is missing or
changed.

The manifest protects itself twice: it records the sha256 of its own content (``digest``,
over the canonical JSON of every other entry), and ``manifest.sha256`` beside it holds the
sha256 of its bytes. An edit that keeps it valid JSON (a category label swapped, a digit of
an azimuth) breaks both, and :func:`verify` (so ``embryo verify``, ``run``, ``assign`` and
``analyze``) names the manifest.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from toolkit.errors import InputError

FORMAT = "embryo-stimulus-set/1"
"""The manifest format this toolkit writes and reads."""

MANIFEST = "manifest.json"
DIGEST = "manifest.sha256"
"""Beside the manifest: the sha256 of its bytes."""
ROLES: tuple[str, ...] = ("train", "test")
"""What an exemplar may serve for: training trials (with feedback) or test trials (novel)."""


class ManifestError(InputError):
    """A stimulus set folder or manifest that is missing, malformed, or not a stimulus set."""


@dataclass(frozen=True)
class Exemplar:
    """One object of a category.

    Attributes
    ----------
    id : str
        Unique in the set, e.g. ``"K-07"``.
    category : str
    role : str
        ``"train"`` or ``"test"``.
    mesh : str
        Path of its mesh, relative to the set's folder.
    origin : dict
        Where it came from: lineage specimen id and genotype, source file, morph or PCA
        weights, and the seed.
    features : dict
        Every shape feature of its mesh (:func:`toolkit.phylogenesis.features.measure`).
    targets : dict
        What its category's per-exemplar targets drew for it: ``image_size`` (its images'
        largest extent), ``luminance`` and ``contrast`` (what its images are lit to show).
    """

    id: str
    category: str
    role: str
    mesh: str
    origin: dict[str, Any] = field(default_factory=dict)
    features: dict[str, float] = field(default_factory=dict)
    targets: dict[str, float] = field(default_factory=dict)

    @property
    def morph_level(self) -> float | None:
        """Its position along a morph continuum of the set (0: the first category's end,
        1: the second's); None for an exemplar on no continuum."""
        return float(self.origin["t"]) if "continuum" in self.origin else None


@dataclass(frozen=True)
class Stimulus:
    """One trial image: an exemplar in one viewpoint, size and scene.

    Attributes
    ----------
    id : str
        Unique in the set, e.g. ``"K-07-v1"``.
    exemplar, category, role : str
        Those of its exemplar.
    image, mask : str
        Paths relative to the set's folder.
    seed : list of int
        The ``SeedSequence`` entropy and spawn key its scene was drawn from.
    scene : dict
        The full :class:`~toolkit.rendering.scene.Scene` it was rendered with.
    measures : dict
        What the image shows, measured from its pixels: the object's area, extent and
        position, and the luminance and contrast of object and background
        (:func:`toolkit.stimset.measures.image_measures`).
    clean : str
        In a camouflaged set, the path of the same view rendered without camouflage (the
        recipe's own material and background, the image's light, no distractors): what an
        observer who has found the object sees of it. ``""`` otherwise.
    """

    id: str
    exemplar: str
    category: str
    role: str
    image: str
    mask: str
    seed: list[int] = field(default_factory=list)
    scene: dict[str, Any] = field(default_factory=dict)
    measures: dict[str, Any] = field(default_factory=dict)
    clean: str = ""

    @property
    def files(self) -> tuple[str, ...]:
        """Its files, relative to the set's folder: image, mask (and clean render)."""
        return (self.image, self.mask, self.clean) if self.clean else (self.image, self.mask)


@dataclass(frozen=True)
class StimulusSet:
    """A loaded stimulus set (see the module docstring)."""

    root: Path
    name: str
    seed: int
    version: str
    recipe: dict[str, Any]
    categories: tuple[str, ...]
    exemplars: tuple[Exemplar, ...]
    stimuli: tuple[Stimulus, ...]
    files: dict[str, str]
    sha256: str
    """Hex sha256 of ``manifest.json``: the identity of the set."""
    digest: str | None = None
    """The content digest the manifest records (``None``: it records none)."""
    content_sha256: str = ""
    """The content digest recomputed from what the manifest holds now."""

    def path(self, relative: str) -> Path:
        """Absolute path of a file of the set."""
        return self.root / relative

    def stimulus(self, stimulus_id: str) -> Stimulus:
        """The stimulus with this id; an unknown id raises :class:`ManifestError`."""
        for s in self.stimuli:
            if s.id == stimulus_id:
                return s
        raise ManifestError(f"stimulus '{stimulus_id}' is not in the set '{self.name}' "
                            f"({self.root})")

    def select(self, category: str | None = None, role: str | None = None
               ) -> list[Stimulus]:
        """The stimuli of ``category`` and ``role`` (``None``: any), in manifest order."""
        return [s for s in self.stimuli
                if (category is None or s.category == category)
                and (role is None or s.role == role)]


def manifest_bytes(name: str, seed: int, recipe: Mapping[str, Any],
                   categories: Sequence[str], exemplars: Sequence[Exemplar],
                   stimuli: Sequence[Stimulus], files: Mapping[str, str]) -> bytes:
    """The bytes of ``manifest.json`` for these records (deterministic, no time stamp)."""
    from toolkit import __version__

    record = {
        "format": FORMAT,
        "toolkit": "embryo-toolkit",
        "version": __version__,
        "name": name,
        "seed": seed,
        "categories": list(categories),
        "exemplars": [asdict(e) for e in exemplars],
        "stimuli": [asdict(s) for s in stimuli],
        "files": dict(sorted(files.items())),
        "recipe": dict(recipe),
    }
    record["digest"] = content_digest(record)
    return (json.dumps(record, indent=1, ensure_ascii=False) + "\n").encode("utf-8")


def content_digest(record: Mapping[str, Any]) -> str:
    """The sha256 of a manifest's content: its canonical JSON without ``digest`` itself."""
    content = {k: v for k, v in record.items() if k != "digest"}
    text = json.dumps(content, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def write_manifest(folder: str | Path, name: str, seed: int, recipe: Mapping[str, Any],
                   categories: Sequence[str], exemplars: Sequence[Exemplar],
                   stimuli: Sequence[Stimulus], extra: Sequence[str] = ()) -> StimulusSet:
    """Hash every file the records name and write ``manifest.json`` atomically.

    Parameters
    ----------
    folder : path-like
        The set's folder; every mesh, image and mask named must already be in it.
    name, seed, recipe, categories, exemplars, stimuli
        The set's contents (see :class:`StimulusSet`).
    extra : sequence of str
        Further files of the set to hash (contact sheets, the lineage), relative paths.

    Returns
    -------
    StimulusSet
        The set as :func:`load_set` would read it back.
    """
    from toolkit.io import sha256_of, write_bytes

    root = Path(folder)
    named = [e.mesh for e in exemplars] + [p for s in stimuli for p in s.files]
    files: dict[str, str] = {}
    for relative in [*named, *extra]:
        path = root / relative
        if not path.is_file():
            raise ManifestError(f"cannot write the manifest of {root}: {relative} is missing")
        files[relative] = sha256_of(path)
    data = manifest_bytes(name, seed, recipe, categories, exemplars, stimuli, files)
    # The digest first, the manifest last: a folder with a manifest is a complete set.
    write_bytes(root / DIGEST, f"{hashlib.sha256(data).hexdigest()}  {MANIFEST}\n".encode())
    write_bytes(root / MANIFEST, data)
    return load_set(root)


def load_set(folder: str | Path) -> StimulusSet:
    """Read the stimulus set in ``folder`` (its manifest only; see :func:`verify`).

    Raises
    ------
    ManifestError
        When the folder or its manifest is missing, or the manifest is malformed.
    """
    root = Path(folder)
    path = root / MANIFEST
    if not root.is_dir():
        raise ManifestError(f"stimulus set folder not found: {root}")
    if not path.is_file():
        raise ManifestError(f"{root} is not a stimulus set: {MANIFEST} is missing "
                            "(build one with `embryo build RECIPE --out DIR`)")
    data = path.read_bytes()
    try:
        record = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ManifestError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        found = record.get("format") if isinstance(record, dict) else type(record).__name__
        raise ManifestError(f"{path}: format {found!r}; expected {FORMAT!r}")
    try:
        exemplars = tuple(Exemplar(**e) for e in record["exemplars"])
        stimuli = tuple(Stimulus(**s) for s in record["stimuli"])
        stimset = StimulusSet(
            root=root, name=str(record["name"]), seed=int(record["seed"]),
            version=str(record["version"]), recipe=dict(record["recipe"]),
            categories=tuple(record["categories"]), exemplars=exemplars, stimuli=stimuli,
            files=dict(record["files"]), sha256=hashlib.sha256(data).hexdigest(),
            digest=record.get("digest"), content_sha256=content_digest(record))
    except KeyError as exc:
        raise ManifestError(f"{path}: entry {exc} is missing") from None
    except (TypeError, ValueError, AttributeError) as exc:
        raise ManifestError(f"{path}: malformed record ({exc})") from None
    for s in stimuli:
        if s.category not in stimset.categories or s.role not in ROLES:
            raise ManifestError(f"{path}: stimulus '{s.id}' has category {s.category!r} and "
                                f"role {s.role!r}; expected one of {list(stimset.categories)} "
                                f"and one of {list(ROLES)}")
        for relative in s.files:
            if relative not in stimset.files:
                raise ManifestError(f"{path}: stimulus '{s.id}' names {relative}, which has "
                                    "no sha256 in 'files'")
    return stimset


def verify(stimset: StimulusSet) -> list[str]:
    """Recompute every file's sha256; one line per file that is missing or changed.

    An empty list means the set is exactly as it was built.
    """
    from toolkit.io import sha256_of

    problems = _manifest_problems(stimset)
    for relative, expected in stimset.files.items():
        path = stimset.path(relative)
        if not path.is_file():
            problems.append(f"missing: {relative}")
            continue
        actual = sha256_of(path)
        if actual != expected:
            problems.append(f"changed: {relative} (sha256 {actual[:12]}..., expected "
                            f"{expected[:12]}...)")
    return problems


def _manifest_problems(stimset: StimulusSet) -> list[str]:
    """The manifest's own check: its recorded content digest and the sha256 beside it."""
    problems = []
    if stimset.digest is None:
        problems.append(f"changed: {MANIFEST} records no digest of its content (written by "
                        "an older toolkit, or edited); expected one (rebuild the set)")
    elif stimset.digest != stimset.content_sha256:
        problems.append(f"changed: {MANIFEST} (its content hashes to "
                        f"{stimset.content_sha256[:12]}..., it records {stimset.digest[:12]}...;"
                        " the manifest was edited)")
    beside = stimset.root / DIGEST
    recorded = beside.read_text(encoding="utf-8", errors="replace").split()[:1] \
        if beside.is_file() else []
    if not recorded:
        problems.append(f"missing: {DIGEST} (the sha256 of {MANIFEST})")
    elif recorded[0] != stimset.sha256:
        problems.append(f"changed: {MANIFEST} (sha256 {stimset.sha256[:12]}..., {DIGEST} "
                        f"says {recorded[0][:12]}...; the manifest was edited)")
    return problems


def require_intact(stimset: StimulusSet) -> None:
    """Raise :class:`ManifestError` naming the first problem :func:`verify` finds, if any."""
    problems = verify(stimset)
    if problems:
        more = f" and {len(problems) - 1} more" if len(problems) > 1 else ""
        raise ManifestError(f"stimulus set {stimset.root} does not match its manifest: "
                            f"{problems[0]}{more} (run `embryo verify {stimset.root}`)")
