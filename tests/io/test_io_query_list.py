"""hloc query_list_with_intrinsics.txt reader/writer."""

from __future__ import annotations

import numpy as np
import pytest

from lsgsfw.io.colmap import ColmapCamera
from lsgsfw.io.errors import FormatError
from lsgsfw.io.query_list import read_query_list, write_query_list


def test_read_hloc_lines(tmp_path):
    (tmp_path / "q.txt").write_text(
        "# hloc style\n"
        "query/night/nexus5x/IMG_001.jpg SIMPLE_RADIAL 1600 1200 1469.2 800 600 -0.0353\n\n"
        "query/day/a.jpg PINHOLE 640 480 500 501 320 240\n"
    )
    queries = read_query_list(tmp_path / "q.txt")
    assert [name for name, _ in queries] == ["query/night/nexus5x/IMG_001.jpg", "query/day/a.jpg"]
    cam = queries[0][1]
    assert (cam.model, cam.width, cam.height) == ("SIMPLE_RADIAL", 1600, 1200)
    np.testing.assert_allclose(cam.params, [1469.2, 800, 600, -0.0353])


def test_round_trip(tmp_path):
    queries = [
        ("a.png", ColmapCamera(1, "OPENCV", 64, 48, np.array([50.0, 51, 32, 24, 0.01, -0.002, 1e-4, 0]))),
        ("sub/b.png", ColmapCamera(2, "SIMPLE_PINHOLE", 32, 24, np.array([25.0, 16, 12]))),
    ]
    write_query_list(tmp_path / "q.txt", queries)
    assert read_query_list(tmp_path / "q.txt") == queries


@pytest.mark.parametrize(
    "line, fragment",
    [("a.jpg PINHOLE 640", "line 1: expected"), ("a.jpg FOV 640 480 1 2 3 4 5", "FOV"),
     ("a.jpg PINHOLE 640 480 1 2 3", "3 params, expected 4"), ("a.jpg PINHOLE 640 x 1 2 3 4", "line 1")],
)
def test_malformed(tmp_path, line, fragment):
    (tmp_path / "q.txt").write_text(line + "\n")
    with pytest.raises(FormatError) as info:
        read_query_list(tmp_path / "q.txt")
    assert "q.txt" in str(info.value) and fragment in str(info.value)


def test_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match="q.txt"):
        read_query_list(tmp_path / "q.txt")


def test_a_name_listed_twice_is_refused_with_both_lines(tmp_path):
    (tmp_path / "q.txt").write_text("a.jpg PINHOLE 640 480 500 500 320 240\n# x\nb.jpg PINHOLE 640 480 500 500 320 240\n"
                                    "a.jpg PINHOLE 640 480 400 400 320 240\n")
    with pytest.raises(FormatError, match="line 4: a.jpg is listed twice \\(first on line 1\\)"):
        read_query_list(tmp_path / "q.txt")


def test_a_list_without_queries_is_refused(tmp_path):
    (tmp_path / "q.txt").write_text("# only a comment\n\n")
    with pytest.raises(FormatError, match="names no query"):
        read_query_list(tmp_path / "q.txt")
