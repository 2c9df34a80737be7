"""Counterbalanced per-participant assignments: response keys, training blocks, test order.

Each participant takes the next *slot*. A slot decides

- the response key of each category: every permutation of the keys over the categories
  (for up to 3 categories; beyond that the cyclic shifts, a Latin square), so each key serves
  each category equally often;
- the order of the training blocks: the training images are dealt into ``blocks`` blocks,
  each holding an equal share of every category, and the blocks are presented in the order
  of one row of a balanced Latin square (Williams 1949: every block comes in every position
  equally often, and follows every other block equally often; ``2 * blocks`` rows when
  ``blocks`` is odd);
- the order of the trials within each block and of the test trials: shuffled from
  ``SeedSequence(seed, spawn_key=(slot,))``, under the design's sequence constraints when it
  sets any (:func:`constrained_order`): at most ``max_run`` trials of one category in a row
  (across the boundaries of training blocks too), and at least ``exemplar_gap`` other trials
  between two images of one exemplar.

Slot ``s`` takes key mapping ``s mod M`` and block order ``(s mod M + s div M) mod R``: over
every ``M * R`` participants from slot 0 each combination of mapping and order occurs exactly
once, and the mappings take turns and so do the orders, so a study stopped part-way through
a cycle is still close to balanced in both. Assignments are deterministic from the set, the
design and the slot, and are kept in ``<set>/assignments/``: ``design.json`` (the design:
the recipe's ``[counterbalance]`` table unless ``embryo assign`` chose another),
``slot-NNN.json`` (one per slot), and ``registry.json`` (which participant took which
slot), so that the next participant takes the next balanced slot and no id is used twice.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from itertools import permutations
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from toolkit.errors import InputError
from toolkit.params import Params, number
from toolkit.stimset.manifest import StimulusSet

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

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(set(self.keys)) != len(self.keys) or not all(
                isinstance(k, str) and k for k in self.keys):
            raise AssignmentError(f"setting 'keys' = {list(self.keys)!r}; expected distinct "
                                  "key names such as ['f', 'j']")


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
    """

    slot: int
    participant: str | None
    keys: dict[str, str]
    block_order: tuple[int, ...]
    training: tuple[tuple[str, ...], ...]
    test: tuple[str, ...]
    manifest_sha256: str
    design: Design

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "slot": self.slot, "participant": self.participant,
                "manifest_sha256": self.manifest_sha256, "design": self.design.to_dict(),
                "keys": self.keys, "block_order": list(self.block_order),
                "training": [list(b) for b in self.training], "test": list(self.test)}

    @classmethod
    def from_dict(cls, data: Any, where: str = "assignment") -> Assignment:
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise AssignmentError(f"{where}: not an assignment; expected format {FORMAT!r}")
        try:
            return cls(int(data["slot"]), data["participant"], dict(data["keys"]),
                       tuple(data["block_order"]), tuple(tuple(b) for b in data["training"]),
                       tuple(data["test"]), str(data["manifest_sha256"]),
                       Design.from_dict(data["design"], "design"))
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


def deal(stimset: StimulusSet, blocks: int) -> list[list[str]]:
    """Training stimulus ids dealt into ``blocks`` blocks, each an equal share of every
    category (in manifest order; the order within a block is shuffled per participant)."""
    dealt: list[list[str]] = [[] for _ in range(blocks)]
    for category in stimset.categories:
        ids = [s.id for s in stimset.select(category, "train")]
        if len(ids) < blocks:
            raise AssignmentError(f"category '{category}' has {len(ids)} training images; "
                                  f"expected at least one per block ({blocks} blocks)")
        for i, stimulus_id in enumerate(ids):
            dealt[i % blocks].append(stimulus_id)
    return dealt


def assignment(stimset: StimulusSet, design: Design, slot: int) -> Assignment:
    """The assignment of ``slot`` (pure: the same inputs give the same assignment)."""
    if slot < 0:
        raise AssignmentError(f"slot {slot}; expected 0 or more")
    mappings = key_mappings(stimset.categories, design.keys)
    orders = williams(design.blocks)
    mapping = mappings[slot % len(mappings)]
    order = orders[(slot % len(mappings) + slot // len(mappings)) % len(orders)]
    rng = np.random.default_rng(np.random.SeedSequence(design.seed, spawn_key=(slot,)))
    dealt = deal(stimset, design.blocks)
    test_ids = [s.id for s in stimset.select(role="test")]
    if not test_ids:
        raise AssignmentError(f"stimulus set {stimset.root} has no test images")
    if not (design.max_run or design.exemplar_gap):
        # No constraints: plain shuffles (the orders of designs from before constraints).
        training = tuple(tuple(dealt[b][i] for i in rng.permutation(len(dealt[b])))
                         for b in order)
        test = tuple(test_ids[i] for i in rng.permutation(len(test_ids)))
    else:
        by_id = {s.id: (s.category, s.exemplar) for s in stimset.stimuli}
        blocks: list[tuple[str, ...]] = []
        before: list[tuple[str, str]] = []  # a run goes on across a block boundary
        for b in order:
            items = [by_id[i] for i in dealt[b]]
            shown = constrained_order(items, rng, design.max_run, design.exemplar_gap, before)
            blocks.append(tuple(dealt[b][i] for i in shown))
            before += [items[i] for i in shown]
        training = tuple(blocks)
        items = [by_id[i] for i in test_ids]
        shown = constrained_order(items, rng, design.max_run, design.exemplar_gap)
        test = tuple(test_ids[i] for i in shown)
    return Assignment(slot, None, mapping, order, training, test, stimset.sha256, design)


ORDER_ATTEMPTS = 200
"""Fresh starts :func:`constrained_order` makes before it gives up on a design."""


def constrained_order(items: list[tuple[str, str]], rng: np.random.Generator, max_run: int,
                      exemplar_gap: int, before: list[tuple[str, str]] | None = None
                      ) -> list[int]:
    """A random order of ``items`` that obeys the sequence constraints.

    Parameters
    ----------
    items : list of (category, exemplar)
        The trials to order.
    rng : numpy.random.Generator
        Draws the order (a pure function of its state).
    max_run : int
        At most this many trials of one category in a row (0: any).
    exemplar_gap : int
        At least this many other trials between two trials of one exemplar (0: any).
    before : list of (category, exemplar), optional
        Trials already shown just before (earlier blocks): runs and gaps continue from them.

    Returns
    -------
    list of int
        Indices into ``items``, in presentation order.

    Raises
    ------
    AssignmentError
        When no order can obey the constraints (a category too many for its run limit), or
        none was found in :data:`ORDER_ATTEMPTS` random starts.

    Each trial is drawn at random from those that break no constraint and leave the rest
    arrangeable under the run limit (each category at most ``max_run`` times one more than
    the trials of other categories left); a start that runs into a dead end (an exemplar's
    gap) is abandoned for a fresh one.
    """
    tail = list(before or [])
    counts: dict[str, int] = {}
    for category, _ in items:
        counts[category] = counts.get(category, 0) + 1
    if max_run and not _arrangeable(counts, *_run_at_end(tail), max_run):
        biggest = max(counts, key=lambda c: counts[c])
        raise AssignmentError(
            f"{counts[biggest]} trials of category '{biggest}' among {len(items)} cannot be "
            f"ordered with max_run = {max_run} (at most {max_run} in a row needs at least "
            f"{-(-counts[biggest] // max_run) - 1} trials of other categories between them); "
            "expected a larger max_run or more even categories")
    for _ in range(ORDER_ATTEMPTS):
        order = _attempt(items, rng, max_run, exemplar_gap, tail, dict(counts))
        if order is not None:
            return order
    raise AssignmentError(f"no order of {len(items)} trials found with max_run = {max_run} and "
                          f"exemplar_gap = {exemplar_gap} in {ORDER_ATTEMPTS} attempts; "
                          "expected a smaller exemplar_gap (fewer views per exemplar) or a "
                          "larger max_run")


def _run_at_end(shown: list[tuple[str, str]]) -> tuple[str | None, int]:
    """The category of the last trial shown and how many of it end the sequence."""
    if not shown:
        return None, 0
    last, run = shown[-1][0], 0
    for category, _ in reversed(shown):
        if category != last:
            break
        run += 1
    return last, run


def _arrangeable(counts: dict[str, int], last: str | None, run: int, max_run: int) -> bool:
    """Whether trials in these ``counts`` can follow a run of ``run`` trials of ``last``
    without any category running longer than ``max_run``: each category needs a trial of
    another between every ``max_run`` of its own (the first ``max_run - run`` of ``last``)."""
    total = sum(counts.values())
    for category, n in counts.items():
        first = max_run - run if category == last else max_run
        if n > first + max_run * (total - n):
            return False
    return True


def _attempt(items: list[tuple[str, str]], rng: np.random.Generator, max_run: int,
             exemplar_gap: int, tail: list[tuple[str, str]], counts: dict[str, int]
             ) -> list[int] | None:
    shown = list(tail)
    seen = {exemplar: len(shown) - 1 - i for i, (_, exemplar) in enumerate(reversed(shown))}
    left = list(range(len(items)))
    order: list[int] = []
    while left:
        last, run = _run_at_end(shown)
        allowed = []
        for i in left:
            category, exemplar = items[i]
            if max_run and category == last and run >= max_run:
                continue
            if exemplar_gap and exemplar in seen and len(shown) - seen[exemplar] <= exemplar_gap:
                continue
            if max_run:
                counts[category] -= 1
                ok = _arrangeable(counts, category, run + 1 if category == last else 1,
                                  max_run)
                counts[category] += 1
                if not ok:
                    continue
            allowed.append(i)
        if not allowed:
            return None
        pick = allowed[int(rng.integers(len(allowed)))]
        left.remove(pick)
        order.append(pick)
        category, exemplar = items[pick]
        counts[category] -= 1
        seen[exemplar] = len(shown)
        shown.append(items[pick])
    return order


def longest_runs(sequence: list[str]) -> dict[str, int]:
    """The longest run of each label in ``sequence``."""
    out: dict[str, int] = {}
    run = 0
    for i, label in enumerate(sequence):
        run = run + 1 if i and sequence[i - 1] == label else 1
        out[label] = max(out.get(label, 0), run)
    return out


def cycle(stimset: StimulusSet, design: Design) -> int:
    """Participants in one full counterbalancing cycle (every mapping with every order)."""
    return len(key_mappings(stimset.categories, design.keys)) * len(williams(design.blocks))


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
        chosen = Assignment(slot, participant, chosen.keys, chosen.block_order,
                            chosen.training, chosen.test, chosen.manifest_sha256, design)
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
    chosen = assignment(stimset, design, taken[participant])
    return Assignment(chosen.slot, participant, chosen.keys, chosen.block_order,
                      chosen.training, chosen.test, chosen.manifest_sha256, design)
