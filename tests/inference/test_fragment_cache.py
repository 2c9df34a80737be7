"""FeatureCache: scores per image sha256 and fragment on disk; only missing pairs computed."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from PIL import Image
from scipy.ndimage import gaussian_filter

import toolkit.inference.fragments as fragments_module
from toolkit.errors import InputError
from toolkit.inference.fragments import FeatureCache, Fragment, images_by_sha256, ncc_max


@pytest.fixture
def counted(monkeypatch):
    """Count the (image, fragment) pairs the cache asks ncc_max for."""
    pairs = []
    real = fragments_module.ncc_max

    def spy(images, frags, window=None, **kw):
        pairs.append(len(images) * len(frags))
        return real(images, frags, window, **kw)

    monkeypatch.setattr(fragments_module, "ncc_max", spy)
    return pairs


def images(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    out = {}
    for _ in range(n):
        x = gaussian_filter(rng.random((40, 40)), 1.5).astype(np.float32)
        x = (x - x.min()) / (x.max() - x.min())
        out[hashlib.sha256(x.tobytes()).hexdigest()] = x
    return out


def test_scores_are_cached_and_only_missing_pairs_computed(tmp_path, counted):
    imgs = images(3)
    first = next(iter(imgs.values()))
    frags = [Fragment.cut(first, (r, r), 8, "a") for r in (2, 10, 20)]
    cache = FeatureCache(tmp_path / "cache")
    scores = cache.scores(imgs, frags[:2])
    np.testing.assert_array_equal(scores, ncc_max(list(imgs.values()), frags[:2]))
    assert counted == [6]
    again = FeatureCache(tmp_path / "cache").scores(imgs, frags[:2])
    np.testing.assert_array_equal(again, scores)
    assert counted == [6]  # nothing recomputed
    both = cache.scores(imgs, frags)
    assert counted == [6, 3]  # only the new fragment, for every image
    np.testing.assert_array_equal(both[:, :2], scores)
    # A windowed score is another key: the same fragment searched near its origin.
    cache.scores(imgs, frags, window=3)
    assert counted == [6, 3, 9]
    files = sorted(p.name for p in (tmp_path / "cache").iterdir())
    assert files == sorted(f"{s}.npz" for s in imgs)  # one file per image, no leftovers
    assert len(cache.read(next(iter(imgs)))) == 6


def test_paths_are_read_only_when_needed_and_hash_checked(tmp_path, counted):
    arrays = list(images(2).values())
    paths = []
    for i, a in enumerate(arrays):
        path = tmp_path / f"im{i}.png"
        Image.fromarray(np.round(a * 255).astype(np.uint8)).save(path)
        paths.append(path)
    by_sha = images_by_sha256(paths)
    assert list(by_sha.values()) == paths
    frag = Fragment.cut(arrays[0], (3, 3), 10, "im0")
    cache = FeatureCache(tmp_path / "c")
    scores = cache.scores(by_sha, [frag])
    assert scores.shape == (2, 1) and counted == [2]
    paths[1].write_bytes(paths[0].read_bytes())  # the file changed since it was shown
    other = Fragment.cut(arrays[0], (5, 5), 10, "im0")
    with pytest.raises(InputError, match="sha256 is"):
        cache.scores(by_sha, [other])
    # A cached score needs no image at all.
    np.testing.assert_array_equal(cache.scores(dict.fromkeys(by_sha, "gone.png"), [frag]),
                                  scores)


def test_bad_keys_and_files(tmp_path):
    cache = FeatureCache(tmp_path)
    with pytest.raises(InputError, match="64 lowercase hex"):
        cache.path("../../etc")
    sha = "a" * 64
    (tmp_path / f"{sha}.npz").write_bytes(b"garbage")
    with pytest.raises(InputError, match="not a feature-cache file"):
        cache.read(sha)
