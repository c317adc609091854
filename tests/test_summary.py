"""Scene summaries: a file read a chunk at a time gives the summary of the scene loaded whole."""

from __future__ import annotations

import pytest

import splatfield as sf
from splatfield.example import random_splats
from splatfield.summary import summarize, summarize_file


@pytest.mark.parametrize("name", ["s.ply", "s.spz", "s.compressed.ply", "s.splat"])
def test_summary_of_a_file_in_chunks_is_the_whole_scenes(tmp_path, name):
    sf.save(random_splats(2000, 1, seed=5), tmp_path / name)
    whole = sf.load(tmp_path / name)
    expected = summarize(whole, sf.io.detect_format(tmp_path / name))
    assert summarize_file(tmp_path / name, chunk_size=300) == expected
    assert expected["count"] == 2000 and expected["bounds"]["min"] == whole.means.min(0).values.tolist()
