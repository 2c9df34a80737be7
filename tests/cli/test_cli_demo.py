"""``embryo demo`` refuses bad settings before it builds anything (the run itself: tests/e2e)."""

import pytest


@pytest.mark.parametrize("option, content, message", [
    ("--recipe", None, "not found"),
    ("--recipe", "[set]\nname = \"demo\"\nseed = ", "given.toml"),
    ("--config", None, "not found"),
    ("--config", "[session]\nnot_a_setting = 1\n", "not_a_setting"),
])
def test_demo_checks_recipe_and_config_first_and_leaves_nothing(cli, tmp_path, option,
                                                                content, message):
    path = tmp_path / "given.toml"
    if content is not None:
        path.write_text(content)
    status, _, err = cli("demo", option, str(path), "--out", str(tmp_path / "out"))
    assert status == 2 and len(err.strip().splitlines()) == 1 and message in err, err
    assert not (tmp_path / "out").exists()
