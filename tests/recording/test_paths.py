"""Output / input path checks of the node parameters (flexride_ros.recording.paths); no ROS."""

from __future__ import annotations

import pytest

from flexride_ros.recording.paths import input_path, output_path


def test_output_and_input_paths(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    assert output_path("~/runs/a.mcap", "record.path") == str(tmp_path / "runs" / "a.mcap")
    # record.path names a bag directory to create: an existing one is refused as such (ros2 bag
    # record refuses it too), in one line naming record.path
    with pytest.raises(
        ValueError,
        match=r"^record.path = '.*ow_bag': that bag directory already exists; "
        r"give a new name or remove it$",
    ):
        (tmp_path / "ow_bag").mkdir()
        output_path(str(tmp_path / "ow_bag"), "record.path")
    with pytest.raises(ValueError, match="record.path .* is a directory; give a file name"):
        (tmp_path / "d.mcap").mkdir()
        output_path(str(tmp_path / "d.mcap"), "record.path")  # an MCAP file name
    with pytest.raises(ValueError, match="rerun.path .* is a directory; give a file name"):
        output_path(str(tmp_path), "rerun.path")
    with pytest.raises(ValueError, match="is a directory"):
        output_path(str(tmp_path) + "/sub/", "record.path")
    (tmp_path / "f.txt").write_text("x")
    with pytest.raises(ValueError, match="is not a directory"):
        output_path(str(tmp_path / "f.txt" / "a.mcap"), "rerun.path")
    with pytest.raises(ValueError, match="empty"):
        output_path("", "record.path")
    with pytest.raises(ValueError, match="NUL"):
        output_path("a\x00b.mcap", "record.path")
    with pytest.raises(ValueError, match="road.file .* is a directory"):
        input_path(str(tmp_path), "road.file")
    with pytest.raises(ValueError, match="no such file"):
        input_path("~/nope.csv", "road.file")
    assert input_path("~/f.txt", "road.file") == str(tmp_path / "f.txt")
