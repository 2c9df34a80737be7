"""Trial schedules from assignments, the learning criterion, and where a resume goes on."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import pytest
from experiment_helpers import add_fragments, stimulus_set

from toolkit.experiment import design
from toolkit.experiment.config import Config
from toolkit.stimset import counterbalance as cb
from toolkit.stimset.manifest import load_set


@pytest.fixture
def stimset(tmp_path_factory, tmp_path):
    return load_set(stimulus_set(tmp_path_factory, tmp_path / "set"))


def config(**sections):
    return Config.from_dict({k: dict(v) for k, v in sections.items()})


def test_schedule_follows_the_assignment(stimset):
    chosen = cb.assignment(stimset, cb.Design(), 3)
    trials = design.schedule(stimset, chosen, Config(), seed=1)
    groups = design.blocks(trials)
    assert [g[0]["phase"] for g in groups] == ["training", "training", "test"]
    assert [tuple(t["stimulus"] for t in g) for g in groups[:2]] == list(chosen.training)
    assert tuple(t["stimulus"] for t in groups[2]) == chosen.test
    for t in trials:
        s = stimset.stimulus(t["stimulus"])
        assert (t["category"], t["image"]) == (s.category, s.image)
        assert t["image_sha256"] == stimset.files[s.image]
        assert t["feedback"] == (t["phase"] == "training")
    assert [t["trial"] for t in groups[0]] == list(range(1, len(groups[0]) + 1))
    assert [t["block"] for t in trials] == sorted(t["block"] for t in trials)


def test_repetitions_reshuffle_each_block_by_the_seed(stimset):
    chosen = cb.assignment(stimset, cb.Design(), 0)
    cfg = config(training={"repetitions": 3})
    trials = design.schedule(stimset, chosen, cfg, seed=5)
    groups = design.blocks(trials)
    assert len(groups) == 3 * 2 + 1
    for i, group in enumerate(groups[:6]):
        assert Counter(t["stimulus"] for t in group) == Counter(chosen.training[i % 2])
    orders = [tuple(t["stimulus"] for t in g) for g in groups[:6]]
    assert orders[0] == chosen.training[0] and orders[1] == chosen.training[1]
    assert design.schedule(stimset, chosen, cfg, seed=5) == trials
    other = design.schedule(stimset, chosen, cfg, seed=6)
    assert [t["stimulus"] for t in other] != [t["stimulus"] for t in trials]
    assert design.schedule_sha256(other) != design.schedule_sha256(trials)


def test_criterion_schedules_max_blocks_and_truncation_renumbers(stimset):
    chosen = cb.assignment(stimset, cb.Design(), 0)
    cfg = config(training={"criterion": 0.8, "max_blocks": 5})
    trials = design.schedule(stimset, chosen, cfg, seed=2)
    assert [g[0]["phase"] for g in design.blocks(trials)] == ["training"] * 5 + ["test"]
    cut = design.truncate_training(trials, 2)
    assert [(g[0]["block"], g[0]["phase"]) for g in design.blocks(cut)] == [
        (1, "training"), (2, "training"), (3, "test")]
    assert [t["stimulus"] for t in cut if t["phase"] == "test"] == list(chosen.test)


def test_phases_can_be_switched(stimset):
    chosen = cb.assignment(stimset, cb.Design(), 0)
    frags = design.load_fragments(add_fragments(stimset.root), stimset.categories)
    trials = design.schedule(stimset, chosen, config(test={"enabled": False},
                                                     fragments={"enabled": True}), 4, frags)
    assert [g[0]["phase"] for g in design.blocks(trials)] == ["training", "training",
                                                               "fragment"]
    fragment = [t for t in trials if t["phase"] == "fragment"]
    assert sorted(t["stimulus"] for t in fragment) == ["fragment:K/f1", "fragment:L/f1",
                                                       "fragment:corner"]
    assert {t["stimulus"]: t["category"] for t in fragment}["fragment:corner"] == ""
    assert all(t["source"] == "fragments" and not t["feedback"] for t in fragment)


def test_fragment_folder_refusals(stimset, tmp_path):
    with pytest.raises(design.ScheduleError, match="not found"):
        design.load_fragments(tmp_path / "none", stimset.categories)
    (tmp_path / "empty").mkdir()
    with pytest.raises(design.ScheduleError, match="no PNG"):
        design.load_fragments(tmp_path / "empty", stimset.categories)
    (tmp_path / "bad" / "Q").mkdir(parents=True)
    (tmp_path / "bad" / "Q" / "x.png").write_bytes(b"png")
    with pytest.raises(design.ScheduleError, match="subfolder 'Q'"):
        design.load_fragments(tmp_path / "bad", stimset.categories)


def test_assignment_must_belong_to_the_set(stimset):
    good = cb.assignment(stimset, cb.Design(), 0)
    design.check_assignment(stimset, good, Config())
    cases = [
        (replace(good, manifest_sha256="0" * 64), "another stimulus set"),
        (replace(good, keys={"K": "f", "M": "j"}), "categories"),
        (replace(good, keys={"K": "f", "L": "f"}), "one key to two"),
        (replace(good, keys={"K": "escape", "L": "j"}), "quit or advance"),
        (replace(good, training=(good.training[0], good.training[0])), "twice"),
        (replace(good, training=(good.training[0],)), "leaves out"),
        (replace(good, test=(*good.test, "K-00-v0")), "not a test stimulus"),
    ]
    for bad, message in cases:
        with pytest.raises(design.ScheduleError, match=message):
            design.check_assignment(stimset, bad, Config())


def _rows(trials, correct=lambda t: True, part=1):
    return [{"block": str(t["block"]), "phase": t["phase"], "trial": str(t["trial"]),
             "stimulus": t["stimulus"], "correct": str(int(correct(t))), "part": str(part)}
            for t in trials]


def test_resume_at_the_next_trial_or_the_unfinished_block(stimset):
    chosen = cb.assignment(stimset, cb.Design(), 1)
    trials = design.schedule(stimset, chosen, Config(), 9)
    done = _rows(trials[:6])
    point = design.resume_point(trials, done, Config())
    assert (point.position, point.trials) == (6, trials)
    block = design.resume_point(trials, done, config(session={"resume_at": "block"}))
    assert block.position == 4  # block 2 begins at the fifth trial
    redone = done + _rows(trials[4:5], part=2)
    assert design.resume_point(trials, redone, Config()).position == 6
    assert design.resume_point(trials, _rows(trials), Config()).position == len(trials)
    assert design.resume_point(trials, [], Config()).position == 0


def test_resume_refuses_rows_of_another_schedule(stimset):
    chosen = cb.assignment(stimset, cb.Design(), 1)
    trials = design.schedule(stimset, chosen, Config(), 9)
    rows = _rows(trials[:3])
    rows[2]["stimulus"] = trials[3]["stimulus"]
    with pytest.raises(design.ScheduleError, match="line 4 holds"):
        design.resume_point(trials, rows, Config(), "P01.csv")
    extra = [*_rows(trials[:2]), {**_rows(trials[:1])[0], "block": "9"}]
    with pytest.raises(design.ScheduleError, match="no trial"):
        design.resume_point(trials, extra, Config())


def test_resume_replays_the_criterion(stimset):
    chosen = cb.assignment(stimset, cb.Design(), 0)
    cfg = config(training={"criterion": 0.75, "max_blocks": 6})
    trials = design.schedule(stimset, chosen, cfg, 3)
    groups = design.blocks(trials)
    # block 1 at 50 %, block 2 at 100 %: training ends after block 2
    first = _rows(groups[0], correct=lambda t: t["trial"] % 2 == 0)
    second = _rows(groups[1])
    point = design.resume_point(trials, first + second, cfg)
    assert [g[0]["phase"] for g in design.blocks(point.trials)] == ["training"] * 2 + ["test"]
    assert point.trials[point.position] == {**groups[-1][0], "block": 3}
    test_rows = _rows(design.blocks(point.trials)[2][:2])
    again = design.resume_point(trials, first + second + test_rows, cfg)
    assert again.position == point.position + 2
    # without reaching it, training goes on
    assert design.resume_point(trials, first, cfg).trials == trials


def test_accuracy_reads_outcomes_and_rows():
    assert design.accuracy([{"correct": True}, {"correct": False}]) == 0.5
    assert design.accuracy([{"correct": "1"}, {"correct": ""}, {"correct": "0"}]) == 0.5
    assert design.accuracy([{"correct": None}]) is None
