import pytest

from toolkit.rendering.scene import (
    Background,
    Light,
    Material,
    Monitor,
    Scene,
    SceneError,
    Size,
    View,
    camouflage,
)


def test_scene_round_trips_and_reads_toml(tmp_path):
    scene = Scene(width=320, view=View(azimuth=-40), material=Material(kind="marble", seed=3))
    assert Scene.from_dict(scene.to_dict()) == scene
    path = tmp_path / "s.toml"
    path.write_text('width = 300\nheight = 200\n[view]\nelevation = 45.0\n'
                    '[background]\nkind = "noise"\ntile = 64\n'
                    '[[lighting.lights]]\ndirection = [1.0, 1.0, 1.0]\nintensity = 0.5\n')
    loaded = Scene.from_toml(path)
    assert (loaded.width, loaded.height, loaded.view.elevation) == (300, 200, 45.0)
    assert loaded.background.kind == "noise" and loaded.lighting.lights[0].intensity == 0.5


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("colour = 3\n", r"s.toml: unknown setting 'colour'"),
        ("[view]\nazimth = 3\n", r"unknown setting 'view.azimth'"),
        ("[view]\nelevation = 100\n", r"setting 'view.elevation' = 100.0 is out of range"),
        ("width = 0\n", r"setting 'width' = 0 is out of range"),
        ('[material]\nkind = "wood"\n', r"setting 'material.kind' = 'wood'; expected one of"),
        ('[material]\nkind = "image"\n', r"needs the path of an image file"),
        ("[background]\ncolor = [1, 2]\n", r"setting 'background.color' has 2 entries"),
        ("position = [2.0, 0.0]\n", r"expected x and y in \[-1, 1\]"),
        ("width = [\n", r"s.toml: not valid TOML"),
    ],
)
def test_bad_scene_files_are_named_precisely(tmp_path, text, message):
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(SceneError, match=message) as info:
        Scene.from_toml(path)
    assert "\n" not in str(info.value)


def test_missing_scene_file():
    with pytest.raises(SceneError, match="scene file not found"):
        Scene.from_toml("/nonexistent/scene.toml")


def test_sizes_in_pixels_degrees_and_fill():
    assert Size(pixels=100).in_pixels(512, 256) == 100
    assert Size().in_pixels(512, 256) == pytest.approx(0.7 * 256)
    monitor = Monitor(width_px=1920, width_cm=53.0, distance_cm=57.0)
    # 5 degrees at 57 cm is 4.98 cm, i.e. about 180 pixels on this monitor.
    assert Size(degrees=5.0, monitor=monitor).in_pixels(512, 512) == pytest.approx(180.4, abs=0.1)


def test_light_and_colour_validation():
    with pytest.raises(SceneError, match="non-zero 3-vector"):
        Light(direction=(0.0, 0.0, 0.0))
    with pytest.raises(SceneError, match=r"integers 0\.\.255"):
        Background(color=(0, 0, 256))


def test_camouflage_shares_one_texture_between_object_and_background():
    scene = camouflage(Scene(), "marble", seed=5, tile=90, distractors=3)
    assert scene.material.kind == scene.background.kind == "marble"
    assert scene.material.seed == scene.background.seed == 5
    assert scene.material.tile == scene.background.tile == 90
    assert scene.distractors.count == 3
    with pytest.raises(SceneError, match="camouflage texture"):
        camouflage(Scene(), "plaid")
