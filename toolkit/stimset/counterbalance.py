"""Counterbalanced per-participant assignments: roles, response keys, blocks, trial orders.

Each participant takes the next *slot*. A slot decides

- which exemplars train and which test: the manifest's roles, or, when the design sets
  ``folds``, a rotation of them: the exemplars of each category are dealt into ``folds``
  folds (in manifest order, the deal running on from one category to the next so the folds
  are as equal as the counts allow), and rotation ``r`` tests on folds ``r, r + 1, ...,
  r + test_folds - 1`` (mod ``folds``) and trains on the others, a cyclic Latin square over
  folds. Over a full cycle every exemplar is a training item for the same number of
  participants and a test item for the same number, so an exemplar's own difficulty is no
  longer confounded with its role;
- the response key of each category: every permutation of the keys over the categories
  (for up to 3 categories; beyond that the cyclic shifts, a Latin square), so each key serves
  each category equally often;
- the order of the training blocks: the training images are dealt into ``blocks`` blocks,
  each holding an equal share of every category (the block sizes as equal as the counts
  allow, or the design's ``block_sizes``), and the blocks are presented in the order of one
  row of a balanced Latin square (Williams 1949: every block comes in every position equally
  often, and follows every other block equally often; ``2 * blocks`` rows when ``blocks`` is
  odd);
- the order of the trials within each block and of the test trials: shuffled from
  ``SeedSequence(seed, spawn_key=(slot,))``, under the design's sequence constraints when it
  sets any (:mod:`toolkit.stimset.sequences`): at most ``max_run`` trials of one category in a
  row (across the boundaries of training blocks too), at least ``exemplar_gap`` other trials
  between two images of one exemplar, and with ``carryover`` every category following every
  category equally often (within one) in each block and in the test.

With ``M`` key mappings, ``R`` block orders and ``F`` rotations (1 without folds), slot ``s``
is ``p = s mod MR`` of run ``q = s div MR``; it takes mapping ``p mod M``, block order
``(p mod M + p div M) mod R`` and rotation ``(p div M + q) mod F``. Over every ``M * R * F``
participants from slot 0 each combination occurs exactly once; the mappings take turns, so
do the orders, and the rotation moves on after every ``M`` participants, so a study stopped
part-way through a cycle is still close to balanced in all three. Assignments are
deterministic from the set, the design and the slot, and are kept in ``<set>/assignments/``:
``design.json`` (the design: the recipe's ``[counterbalance]`` table unless ``embryo
assign`` chose another), ``slot-NNN.json`` (one per slot), and ``registry.json`` (which
participant took which slot), so that the next participant takes the next balanced slot and
no id is used twice.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from itertools import permutations
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from toolkit.errors import InputError
from toolkit.params import Params, number
from toolkit.stimset.manifest import StimulusSet
from toolkit.stimset.sequences import SequenceError, constrained_order

FORMAT = "embryo-assignment/1"
FOLDER = "assignments"


class AssignmentError(InputError):
    """A counterbalancing design or assignment that cannot be used."""


@dataclass(frozen=True)
class Design(Params):
    """How participants are counterbalanced (see the module docstring)."""

    NOUN: ClassVar[str] = "setting"
    ERROR: ClassVar[type[InputError]] = AssignmentError
    FILE: ClassVar[str] = "design"

    keys: tuple[str, ...] = ("f", "j")
    blocks: int = number(2, 1, 100, "training blocks the training images are dealt into")
    seed: int = number(0, 0, 2**32 - 1, "seed of the trial orders")
    max_run: int = number(0, 0, 10000, "most trials of one category in a row (0: any)")
    exemplar_gap: int = number(0, 0, 10000, "least other trials between two images of one "
                                            "exemplar (0: any)")
    folds: int = number(0, 0, 1000, "folds the exemplars are dealt into, whose roles rotate "
                                    "over participants (0: the manifest's roles)")
    test_folds: int = number(1, 1, 999, "folds each participant is tested on")
    block_sizes: tuple[int, ...] = ()
    """Training trials in each block (empty: as equal as the counts allow)."""
    carryover: bool = False
    """Every category follows every category equally often in each block and the test."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(set(self.keys)) != len(self.keys) or not all(
                isinstance(k, str) and k for k in self.keys):
            raise AssignmentError(f"setting 'keys' = {list(self.keys)!r}; expected distinct "
                                  "key names such as ['f', 'j']")
        if self.folds == 1:
            raise AssignmentError("setting 'folds' = 1; expected 0 (the manifest's roles) or "
                                  "at least 2 folds to rotate")
        if self.folds and self.test_folds >= self.folds:
            raise AssignmentError(f"setting 'test_folds' = {self.test_folds} of {self.folds} "
                                  "folds; expected fewer, so that some fold trains")
        if not self.folds and self.test_folds != 1:
            raise AssignmentError(f"setting 'test_folds' = {self.test_folds} without folds; "
                                  "expected 'folds' as well")
        if self.block_sizes and (len(self.block_sizes) != self.blocks
                                 or min(self.block_sizes) < 1):
            raise AssignmentError(f"setting 'block_sizes' = {list(self.block_sizes)}; "
                                  f"expected {self.blocks} sizes of at least 1, one per block")
        if self.carryover and self.max_run == 1:
            raise AssignmentError("settings 'carryover' and 'max_run' = 1: carry-over balance "
                                  "has each category follow itself too; expected max_run 0 or "
                                  "at least 2")

    @property
    def rotations(self) -> int:
        """Ways the roles rotate (1: the manifest's roles)."""
        return self.folds or 1


@dataclass(frozen=True)
class Assignment:
    """What one participant does.

    Attributes
    ----------
    slot : int
        Its place in the counterbalancing cycle.
    participant : str or None
        Who took it (``None`` until claimed).
    keys : dict
        Response key of each category.
    block_order : tuple of int
        Which of the dealt blocks comes first, second, ...
    training : tuple of tuple of str
        Stimulus ids of each training block, in presentation order.
    test : tuple of str
        Stimulus ids of the test trials, in presentation order.
    manifest_sha256 : str
        The stimulus set it belongs to.
    design : Design
    rotation : int
        Which rotation of the folds' roles (0 without folds).
    roles : dict
        This participant's own split: the role (``"train"`` or ``"test"``) of every exemplar.
    """

    slot: int
    participant: str | None
    keys: dict[str, str]
    block_order: tuple[int, ...]
    training: tuple[tuple[str, ...], ...]
    test: tuple[str, ...]
    manifest_sha256: str
    design: Design
    rotation: int
    roles: dict[str, str]

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "slot": self.slot, "participant": self.participant,
                "manifest_sha256": self.manifest_sha256, "design": self.design.to_dict(),
                "keys": self.keys, "block_order": list(self.block_order),
                "rotation": self.rotation, "roles": self.roles,
                "training": [list(b) for b in self.training], "test": list(self.test)}

    @classmethod
    def from_dict(cls, data: Any, where: str = "assignment") -> Assignment:
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise AssignmentError(f"{where}: not an assignment; expected format {FORMAT!r}")
        try:
            return cls(int(data["slot"]), data["participant"], dict(data["keys"]),
                       tuple(data["block_order"]), tuple(tuple(b) for b in data["training"]),
                       tuple(data["test"]), str(data["manifest_sha256"]),
                       Design.from_dict(data["design"], "design"), int(data["rotation"]),
                       dict(data["roles"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise AssignmentError(f"{where}: malformed assignment ({exc})") from None


def key_mappings(categories: tuple[str, ...], keys: tuple[str, ...]
                 ) -> list[dict[str, str]]:
    """Every balanced way to give each category its own key."""
    if len(keys) != len(categories):
        raise AssignmentError(f"{len(keys)} response keys {list(keys)} for "
                              f"{len(categories)} categories {list(categories)}; expected "
                              "one key per category")
    if len(keys) <= 3:
        orders = list(permutations(keys))
    else:
        orders = [keys[i:] + keys[:i] for i in range(len(keys))]
    return [dict(zip(categories, order, strict=True)) for order in orders]


def williams(n: int) -> list[tuple[int, ...]]:
    """Rows of a balanced Latin square of order ``n`` (``2n`` rows when ``n`` is odd)."""
    first = [0]
    for j in range(1, n):
        first.append((j + 1) // 2 if j % 2 else n - j // 2)
    rows = [tuple((x + r) % n for x in first) for r in range(n)]
    if n % 2 and n > 1:
        rows += [tuple(reversed(row)) for row in rows]
    return rows


def folds(stimset: StimulusSet, design: Design) -> dict[str, int]:
    """The fold of every exemplar (all in fold 0 without folds; with folds, morphs of a
    continuum, always test items, have none).

    Each category's exemplars are dealt in manifest order, the deal running on from one
    category to the next, so every fold holds ``n // folds`` or one more of each category
    and the folds differ in size by at most one.
    """
    if not design.folds:
        return {e.id: 0 for e in stimset.exemplars}
    dealt: dict[str, int] = {}
    for category in stimset.categories:
        # Morphs of a continuum are always test items: they rotate with no fold.
        members = [e for e in stimset.exemplars if e.category == category
                   and e.morph_level is None]
        if len(members) < design.folds:
            raise AssignmentError(f"category '{category}' has {len(members)} exemplars; "
                                  f"expected at least one per fold ({design.folds} folds)")
        for e in members:
            dealt[e.id] = len(dealt) % design.folds
    views = {e: sum(s.exemplar == e for s in stimset.stimuli) for e in dealt}
    if len(set(views.values())) > 1:
        most, fewest = max(views, key=views.__getitem__), min(views, key=views.__getitem__)
        raise AssignmentError(f"folds rotate the exemplars' roles, so each needs as many "
                              f"images; {most} has {views[most]} and {fewest} {views[fewest]} "
                              "(expected views_train = views_test in the recipe)")
    return dealt


def roles(stimset: StimulusSet, design: Design, rotation: int) -> dict[str, str]:
    """The role of every exemplar under ``rotation`` (the manifest's without folds)."""
    if not design.folds:
        return {e.id: e.role for e in stimset.exemplars}
    dealt = folds(stimset, design)
    return {e.id: "test" if e.id not in dealt or (dealt[e.id] - rotation) % design.folds
            < design.test_folds else "train" for e in stimset.exemplars}


def deal(training: list[tuple[str, str]], sizes: list[int]) -> list[list[str]]:
    """Training stimulus ids, given as (id, category) grouped by category, dealt into blocks
    of these ``sizes``: each item goes to the block furthest behind its share so far, so
    every block holds its share of every category (within one) and equal sizes deal round
    robin."""
    n = len(training)
    dealt: list[list[str]] = [[] for _ in sizes]
    for j, (stimulus_id, _) in enumerate(training):
        # Block b is owed (j + 1) * sizes[b] / n items by now and holds len(dealt[b]) (times
        # n, in integers); a full block is owed nothing; ties go to the first block.
        owed = [(len(got) < size, (j + 1) * size - len(got) * n)
                for size, got in zip(sizes, dealt, strict=True)]
        dealt[owed.index(max(owed))].append(stimulus_id)
    return dealt


def block_sizes(design: Design, trials: int) -> list[int]:
    """Training trials in each block: the design's, or as equal as ``trials`` allow."""
    if design.block_sizes:
        if sum(design.block_sizes) != trials:
            raise AssignmentError(f"setting 'block_sizes' = {list(design.block_sizes)} adds "
                                  f"up to {sum(design.block_sizes)}; expected the {trials} "
                                  "training trials of each participant")
        return list(design.block_sizes)
    base, more = divmod(trials, design.blocks)
    return [base + (b < more) for b in range(design.blocks)]


def combination(stimset: StimulusSet, design: Design, slot: int
                ) -> tuple[dict[str, str], tuple[int, ...], int]:
    """The key mapping, block order and rotation of ``slot`` (see the module docstring)."""
    if slot < 0:
        raise AssignmentError(f"slot {slot}; expected 0 or more")
    mappings = key_mappings(stimset.categories, design.keys)
    orders = williams(design.blocks)
    m = len(mappings)
    q, p = divmod(slot, m * len(orders))
    return (mappings[p % m], orders[(p % m + p // m) % len(orders)],
            (p // m + q) % design.rotations)


def assignment(stimset: StimulusSet, design: Design, slot: int) -> Assignment:
    """The assignment of ``slot`` (pure: the same inputs give the same assignment)."""
    mapping, order, rotation = combination(stimset, design, slot)
    split = roles(stimset, design, rotation)
    rng = np.random.default_rng(np.random.SeedSequence(design.seed, spawn_key=(slot,)))
    by_category = {c: [s for s in stimset.stimuli if s.category == c and split[s.exemplar] ==
                       "train"] for c in stimset.categories}
    for category, shown in by_category.items():
        if len(shown) < design.blocks:
            raise AssignmentError(f"category '{category}' has {len(shown)} training images"
                                  f"{f' in rotation {rotation}' if design.folds else ''}; "
                                  f"expected at least one per block ({design.blocks} blocks)")
    training_items = [(s.id, c) for c, shown in by_category.items() for s in shown]
    if design.carryover and not design.block_sizes:
        # Carry-over balance needs every category equally often in a block: each category
        # is dealt on its own from the first block, the blocks' sizes giving way instead.
        dealt: list[list[str]] = [[] for _ in range(design.blocks)]
        for c, shown in by_category.items():
            own = deal([(s.id, c) for s in shown], block_sizes(design, len(shown)))
            for block, ids in zip(dealt, own, strict=True):
                block += ids
    else:
        dealt = deal(training_items, block_sizes(design, len(training_items)))
    test_ids = [s.id for s in stimset.stimuli if split[s.exemplar] == "test"]
    if not test_ids:
        raise AssignmentError(f"stimulus set {stimset.root} has no test images")
    try:
        training, test = _orders(stimset, design, rng, [dealt[b] for b in order], test_ids)
    except SequenceError as exc:
        raise AssignmentError(str(exc)) from None
    return Assignment(slot, None, mapping, order, training, test, stimset.sha256, design,
                      rotation, split)


def _orders(stimset: StimulusSet, design: Design, rng: np.random.Generator,
            blocks: list[list[str]], test_ids: list[str]
            ) -> tuple[tuple[tuple[str, ...], ...], tuple[str, ...]]:
    """The training blocks (in presentation order) and the test, each in trial order."""
    if not (design.max_run or design.exemplar_gap or design.carryover):
        # No constraints: plain shuffles (the orders of designs from before constraints).
        training = tuple(tuple(ids[i] for i in rng.permutation(len(ids))) for ids in blocks)
        return training, tuple(test_ids[i] for i in rng.permutation(len(test_ids)))
    by_id = {s.id: (s.category, s.exemplar) for s in stimset.stimuli}
    shown_blocks: list[tuple[str, ...]] = []
    before: list[tuple[str, str]] = []  # a run goes on across a block boundary
    for ids in blocks:
        items = [by_id[i] for i in ids]
        shown = constrained_order(items, rng, design.max_run, design.exemplar_gap, before,
                                  design.carryover)
        shown_blocks.append(tuple(ids[i] for i in shown))
        before += [items[i] for i in shown]
    items = [by_id[i] for i in test_ids]
    shown = constrained_order(items, rng, design.max_run, design.exemplar_gap,
                              carryover=design.carryover)
    return tuple(shown_blocks), tuple(test_ids[i] for i in shown)


def cycle(stimset: StimulusSet, design: Design) -> int:
    """Participants in one full counterbalancing cycle (every mapping with every order and
    every rotation)."""
    return (len(key_mappings(stimset.categories, design.keys)) * len(williams(design.blocks))
            * design.rotations)


def folder(stimset: StimulusSet) -> Path:
    return stimset.root / FOLDER


def prepare(stimset: StimulusSet, design: Design, participants: int) -> list[Path]:
    """Write the design and the first ``participants`` slots into ``<set>/assignments/``.

    A folder already holding another design is refused (it would unbalance the slots
    already taken); the same design again is fine and writes nothing new.
    """
    from toolkit.io import write_text

    if participants < 1:
        raise AssignmentError(f"participants {participants}; expected at least 1")
    where = folder(stimset)
    # Validate everything, then write: every slot is made before the design is recorded.
    made = [assignment(stimset, design, slot) for slot in range(participants)]
    with _locked(stimset):
        existing = load_design(stimset)
        if existing is not None and existing != design:
            raise AssignmentError(f"{where} already holds a different design "
                                  f"({json.dumps(existing.to_dict())}); expected "
                                  f"{json.dumps(design.to_dict())} or a new stimulus set")
        where.mkdir(exist_ok=True)
        if existing is None:
            write_text(where / "design.json", _design_text(stimset, design))
        paths = []
        for chosen in made:
            path = where / f"slot-{chosen.slot:03d}.json"
            if not path.exists():
                write_text(path, json.dumps(chosen.to_dict(), indent=1) + "\n")
            paths.append(path)
    return paths


def _design_text(stimset: StimulusSet, design: Design) -> str:
    return json.dumps({"format": FORMAT, "manifest_sha256": stimset.sha256,
                       "design": design.to_dict()}, indent=1) + "\n"


def recipe_design(stimset: StimulusSet) -> Design:
    """The design the set's recipe asks for (its ``[counterbalance]`` table)."""
    table = stimset.recipe.get("set", {}).get("counterbalance", {})
    try:
        return Design.from_dict(table, "counterbalance")
    except InputError as exc:
        raise AssignmentError(f"{stimset.root / 'manifest.json'}: {exc}") from None


def load_design(stimset: StimulusSet) -> Design | None:
    """The design in ``<set>/assignments/design.json``, or ``None`` when there is none."""
    path = folder(stimset) / "design.json"
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        design_data = data["design"]
        sha = data["manifest_sha256"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise AssignmentError(f"{path}: malformed design ({exc})") from None
    if sha != stimset.sha256:
        raise AssignmentError(f"{path} belongs to another stimulus set (manifest sha256 "
                              f"{sha[:12]}..., expected {stimset.sha256[:12]}...)")
    return Design.from_dict(design_data, "design")


def registry(stimset: StimulusSet) -> dict[str, int]:
    """Which participant took which slot."""
    path = folder(stimset) / "registry.json"
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return {str(k): int(v) for k, v in data["participants"].items()}
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise AssignmentError(f"{path}: malformed registry ({exc})") from None


@contextmanager
def _locked(stimset: StimulusSet, timeout: float = 10.0) -> Iterator[None]:
    """Hold the set's assignment lock, so that two sessions starting at once take different
    slots (an operating-system lock on the set's folder: it dies with its process)."""
    from toolkit.io.lock import locked

    with locked(stimset.root, "a session start or `embryo assign` on this set", timeout,
                AssignmentError):
        yield


def claim(stimset: StimulusSet, participant: str) -> Assignment:
    """Give ``participant`` the next free slot and record it; a reused id is refused.

    Uses the set's design (``embryo assign`` writes it; without one, the recipe's).
    """
    from toolkit.io import write_text

    if not participant or not participant.replace("-", "").replace("_", "").isalnum():
        raise AssignmentError(f"participant id {participant!r}; expected letters, digits, "
                              "'-' or '_'")
    where = folder(stimset)
    with _locked(stimset):
        design = load_design(stimset)
        taken = registry(stimset)
        if participant in taken:
            raise AssignmentError(f"participant '{participant}' already has slot "
                                  f"{taken[participant]} in {where}; expected a new id "
                                  "(use --resume to continue that session)")
        slot = len(taken)
        chosen = assignment(stimset, design or recipe_design(stimset), slot)
        where.mkdir(exist_ok=True)
        if design is None:
            design = recipe_design(stimset)
            write_text(where / "design.json", _design_text(stimset, design))
        chosen = replace(chosen, participant=participant, design=design)
        taken[participant] = slot
        write_text(where / "registry.json",
                   json.dumps({"format": FORMAT, "participants": taken}, indent=1) + "\n")
    return chosen


def assigned(stimset: StimulusSet, participant: str) -> Assignment:
    """The assignment ``participant`` already claimed (for resuming a session)."""
    taken = registry(stimset)
    if participant not in taken:
        raise AssignmentError(f"participant '{participant}' has no slot in "
                              f"{folder(stimset)}; nothing to resume")
    design = load_design(stimset) or recipe_design(stimset)
    return replace(assignment(stimset, design, taken[participant]), participant=participant)
