"""The session config: defaults, the study's config.toml, one clear line for every mistake."""

from __future__ import annotations

import pytest
from experiment_helpers import REPO

from toolkit.experiment.config import Config, ConfigError, frames, load_config


def test_the_studys_config_is_the_documented_defaults():
    path = REPO / "experiments" / "category_learning" / "config.toml"
    assert load_config(path) == Config()
    assert Config.from_dict(Config().to_dict()) == Config()


@pytest.mark.parametrize(("data", "message"), [
    ({"windw": {}}, "unknown setting 'windw'"),
    ({"stimulus": {"duraton_s": 1}}, "unknown setting 'stimulus.duraton_s'"),
    ({"stimulus": {"duration_s": 2.0, "response_s": 1.0}},
     "'stimulus.response_s' = 1.0 is shorter than 'duration_s'"),
    ({"stimulus": {"units": "inch"}}, "'stimulus.units' = 'inch'; expected one of pix"),
    ({"window": {"size": [10, 10]}}, "'window.size' = [10, 10]"),
    ({"window": {"color": [0, 0, 300]}}, "'window.color'"),
    ({"window": {"pacing": "tearing"}}, "'window.pacing'"),
    ({"feedback": {"correct": "Yes! {answer}"}}, "'feedback.correct' uses the placeholder "
     "{answer}; expected only {category}"),
    ({"text": {"end": "Bye {keys}"}}, "'text.end' uses the placeholder {keys}; expected no"),
    ({"text": {"instructions": "Press {keys"}}, "'text.instructions'"),
    ({"training": {"criterion": 1.5}}, "'training.criterion' = 1.5 is out of range"),
    ({"training": {"repetitions": 1.5}}, "'training.repetitions' = 1.5; expected an integer"),
    ({"keys": {"advance": "escape"}}, "'keys.advance' = 'escape'"),
    ({"keys": {"quit": []}}, "'keys.quit' = []"),
    ({"session": {"resume_at": "start"}}, "'session.resume_at' = 'start'"),
    ({"test": {"enabled": "yes"}}, "'test.enabled' = 'yes'; expected true or false"),
    ({"experiment": {"data_file": "{expName}_{date}"}},
     "'experiment.data_file' = '{expName}_{date}'; expected a file name stem with "
     "{participant}"),
    ({"experiment": {"data_file": "data/{participant}"}}, "and no folder"),
    ({"experiment": {"data_file": "{participant}_{time}"}},
     "'experiment.data_file' uses the placeholder {time}; expected only {participant}, "
     "{expName}, {session}, {date}"),
    ({"experiment": {"name": "my study"}}, "'experiment.name' = 'my study'"),
    ({"experiment": {"fields": ["age", "session"]}}, "'experiment.fields' = ['age', "
     "'session']; expected distinct names"),
    ({"monitor": {"gamma": 0.05}}, "'monitor.gamma' = 0.05"),
    ({"monitor": {"name": "../lab"}}, "'monitor.name' = '../lab'"),
    ({"feedback": {"incorrect_color": [255, 0]}}, "'feedback.incorrect_color'"),
    ({"text": {"prompt": "{category}"}}, "'text.prompt' uses the placeholder {category}"),
    ({"photodiode": {"corner": "middle"}}, "'photodiode.corner' = 'middle'"),
])
def test_bad_settings_are_named(data, message):
    with pytest.raises(ConfigError) as err:
        Config.from_dict(data)
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_a_bad_file_names_itself(tmp_path):
    path = tmp_path / "config.toml"
    path.write_text("[stimulus]\nsize = -1\n")
    with pytest.raises(ConfigError, match=r"config.toml: setting 'stimulus.size' = -1"):
        load_config(path)
    path.write_text("[stimulus\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(path)
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "none.toml")


def test_seconds_become_whole_frames():
    assert frames(1.0, 60.0) == 60
    assert frames(0.05, 60.0) == 3
    assert frames(0.001, 60.0) == 1  # something asked for is shown at least once
    assert frames(0.0, 144.0) == 0
    assert frames(0.5, 59.94) == 30
