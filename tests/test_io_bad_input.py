"""Bad input: one clear line on stderr, exit code 3, no traceback."""

from __future__ import annotations

import logfactory as lf
import pytest
from mcap.writer import Writer


def _one_line_error(code, out, err):
    assert code == 3
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("WARNING")]
    assert len(lines) == 1, err
    assert lines[0].startswith("doorlog: error:")
    assert "Traceback" not in err


def test_missing_file(tmp_path, cli):
    _one_line_error(*cli("info", tmp_path / "nope.mcap"))


def test_not_a_log(tmp_path, cli):
    p = tmp_path / "notes.mcap"
    p.write_text("hello, I am text\n")
    _one_line_error(*cli("info", p))


def test_zero_length_file(tmp_path, cli):
    p = tmp_path / "empty.bag"
    p.write_bytes(b"")
    _one_line_error(*cli("info", p))


def test_garbage_after_the_mcap_magic_is_a_truncated_log_not_a_crash(tmp_path, cli):
    # the bytes after the magic read as a record whose length is petabytes: no attempt to read it
    p = tmp_path / "garbage.mcap"
    p.write_bytes(b"\x89MCAP0\r\n" + b"not really a log" * 8)
    code, out, err = cli("frames", p, "--out", tmp_path / "f.parquet")
    _one_line_error(code, out, err)
    assert "truncated record at byte 8" in err and "no RGB image topic" in err
    assert not (tmp_path / "f.parquet").exists()


def test_directory_without_metadata(tmp_path, cli):
    _one_line_error(*cli("info", tmp_path))


def test_unknown_message_encoding(tmp_path, cli):
    p = tmp_path / "json.mcap"
    with p.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("Thing", "jsonschema", b"{}")
        cid = w.register_channel("/thing", "json", sid)
        w.add_message(cid, 1, b'{"a": 1}', 1)
        w.finish()
    code, out, err = cli("info", p)
    _one_line_error(code, out, err)
    assert "encoding" in err


def test_missing_topic(tmp_path, cli):
    lf.write_ros1_bag(tmp_path / "a.bag")
    cfg = tmp_path / "c.yaml"
    cfg.write_text("topics:\n  depth: [/no/such/depth]\n")
    code, out, err = cli(
        "frames", tmp_path / "a.bag", "--out", tmp_path / "f.parquet", "--log-config", cfg
    )
    _one_line_error(code, out, err)
    assert "/no/such/depth" in err
    assert not (tmp_path / "f.parquet").exists()


@pytest.mark.parametrize(
    "text",
    ["topics: [1, 2]\n", "frames:\n  pair_tolerance_s: fast\n", "nonsense_key: 1\n", "a: [\n"],
)
def test_bad_config(tmp_path, cli, text):
    lf.write_ros1_bag(tmp_path / "a.bag")
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text)
    _one_line_error(
        *cli("frames", tmp_path / "a.bag", "--out", tmp_path / "f.parquet", "--log-config", cfg)
    )


def test_corrupt_image_bytes_skipped_with_warning(tmp_path):
    """A message whose bytes are garbage is skipped with a warning; the others decode."""
    from doorlog.io import open_log
    from doorlog.io.msgs import image
    from doorlog.io.writer import TYPESTORE

    p = tmp_path / "c.mcap"
    with p.open("wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        text, _ = TYPESTORE.generate_msgdef("sensor_msgs/msg/Image")
        sid = w.register_schema("sensor_msgs/msg/Image", "ros2msg", text.encode())
        cid = w.register_channel("/img", "cdr", sid)
        import numpy as np

        good = bytes(
            TYPESTORE.serialize_cdr(
                image(np.zeros((4, 4, 3), np.uint8), 1, "cam"), "sensor_msgs/msg/Image"
            )
        )
        w.add_message(cid, 1, good, 1)
        w.add_message(cid, 2, good[:20], 2)  # cut short
        w.add_message(cid, 3, good, 3)
        w.finish()
    with open_log(p) as r:
        msgs = list(r.messages(["/img"]))
        assert [m.log_time_ns for m in msgs] == [1, 3]
        assert any("corrupt" in w for w in r.warnings)
