"""`write_bytes` replaces a file whole: a run killed before the rename leaves the old bytes."""

from __future__ import annotations

import os

import pytest

from pantry import atomic


def test_write_bytes_writes_the_bytes(tmp_path) -> None:
    target = tmp_path / "sub" / "f.bin"
    atomic.write_bytes(target, b"new contents")
    assert target.read_bytes() == b"new contents"
    assert sorted(p.name for p in target.parent.iterdir()) == ["f.bin"]


def test_a_kill_at_the_rename_leaves_the_old_file_whole(tmp_path, monkeypatch) -> None:
    """The process dies at the rename (injected in-process): readers must still see the old file."""
    target = tmp_path / "metrics.json"
    target.write_bytes(b'{"old": 1}')

    class Killed(BaseException):
        pass

    def die(*args, **kwargs):
        raise Killed

    monkeypatch.setattr(os, "replace", die)
    monkeypatch.setattr(os, "rename", die)
    with pytest.raises(Killed):
        atomic.write_bytes(target, b'{"new": 2, "much": "longer than the old one"}')
    assert target.read_bytes() == b'{"old": 1}'  # in place, it would hold the new (or half) bytes


def test_write_bytes_gives_the_file_a_new_inode_each_time(tmp_path) -> None:
    """A reader holding the old file open keeps reading the old bytes (rename, not rewrite)."""
    target = tmp_path / "f.bin"
    atomic.write_bytes(target, b"first")
    with open(target, "rb") as reader:
        atomic.write_bytes(target, b"second, longer")
        assert reader.read() == b"first"
    assert target.read_bytes() == b"second, longer"
