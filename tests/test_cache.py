"""The user cache's writers: an entry is written whole or not at all."""

import logging

import numpy as np

from binpick._cache import save_npz, save_text


def test_an_entry_is_written_whole_and_renamed_into_place(tmp_path):
    path = tmp_path / "grid.npz"
    assert save_npz(path, {"a": np.arange(5), "b": np.eye(2)}, compressed=True)
    with np.load(path) as z:
        np.testing.assert_array_equal(z["a"], np.arange(5))
        np.testing.assert_array_equal(z["b"], np.eye(2))
    assert save_text(tmp_path / "sym.json", '{"order": 6}')
    assert (tmp_path / "sym.json").read_text() == '{"order": 6}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.npz", "sym.json"]  # no temporary left


def test_a_refused_write_leaves_nothing_and_says_so(tmp_path, caplog):
    folder = tmp_path / "gone"  # a folder that is not there: every write is refused
    with caplog.at_level(logging.WARNING, logger="binpick._cache"):
        assert not save_npz(folder / "grid.npz", {"a": np.arange(3)})
        assert not save_text(folder / "sym.json", "{}")
    assert not folder.exists()
    assert "could not write the cache entry" in caplog.text
