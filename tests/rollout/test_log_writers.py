"""The Rust MCAP writer (foxglove-sdk) writes what the pure-Python `mcap` writer writes.

The Python writer is the reference: the same episodes through both must give the
same messages (topic, log and publish times, bytes), attachments and metadata to
the `mcap` reader, the same chunk per episode, and the same channels and rows to
Rerun's MCAP importer.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader

from pantry.rollout.logs.rollout_log import MCAP_WRITERS, RolloutLogWriter, read_rollout_log
from tests.rollout.test_log import CONFIG, PROVENANCE, synthetic_episode


def _write(path: Path, episodes, kind: str) -> Path:
    with RolloutLogWriter(path, config_yaml=CONFIG, provenance=PROVENANCE, mcap_writer=kind) as log:
        for e in episodes:
            log.write_header(e.header)
            for step in e.steps:
                log.write_step(step)
            log.write_outcome(e.outcome)
    return path


@pytest.fixture
def logs(tmp_path: Path) -> dict[str, Path]:
    episodes = [synthetic_episode(0), synthetic_episode(1, n=3, with_probs=False), synthetic_episode(2, n=9)]
    return {kind: _write(tmp_path / f"{kind}.mcap", episodes, kind) for kind in MCAP_WRITERS}


def _as_mcap_sees_it(path: Path) -> dict:
    with open(path, "rb") as f:
        reader = make_reader(f)
        messages = [
            (channel.topic, schema.name, channel.message_encoding, m.log_time, m.publish_time, m.data)
            for schema, channel, m in reader.iter_messages(log_time_order=False)
        ]
        summary = reader.get_summary()
        attachments = [(a.name, a.media_type, a.data) for a in reader.iter_attachments()]
        metadata = [(m.name, m.metadata) for m in reader.iter_metadata()]
    chunks = [(c.message_start_time, c.message_end_time) for c in summary.chunk_indexes]
    return {"messages": messages, "attachments": attachments, "metadata": metadata, "chunks": chunks}


def test_both_writers_give_the_mcap_reader_the_same_file_contents(logs: dict[str, Path]) -> None:
    rust, python = _as_mcap_sees_it(logs["rust"]), _as_mcap_sees_it(logs["python"])
    assert rust == python
    assert len(rust["chunks"]) == 3  # one chunk per episode


def test_both_writers_read_back_as_the_same_episodes(logs: dict[str, Path]) -> None:
    assert read_rollout_log(logs["rust"]).episodes == read_rollout_log(logs["python"]).episodes


def test_rerun_imports_both_writers_files_alike(logs: dict[str, Path]) -> None:
    import rerun.chunk as rc

    def seen(path: Path) -> tuple[dict, dict]:
        reader = rc.McapReader(path)
        info = {c.topic: (c.message_count, c.schema.name) for c in reader.info().channels}
        rows: dict[str, int] = {}
        for chunk in reader.stream():
            if not chunk.is_static:
                rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
        return info, rows

    assert seen(logs["rust"]) == seen(logs["python"])


def test_the_rust_writer_gives_the_same_bytes_twice(tmp_path: Path, logs: dict[str, Path]) -> None:
    again = _write(
        tmp_path / "again.mcap",
        [synthetic_episode(0), synthetic_episode(1, n=3, with_probs=False), synthetic_episode(2, n=9)],
        "rust",
    )
    assert again.read_bytes() == logs["rust"].read_bytes()
