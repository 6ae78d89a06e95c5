"""The recorder in real rclpy processes: counts, metadata.yaml, independent MCAP decoding, SIGINT, SIGKILL.

Each test session gets its own ROS_DOMAIN_ID (lock file per id) and LOCALHOST discovery; every wait has
a timeout of at least 10 s; processes are always torn down (SIGINT, then SIGTERM, then SIGKILL).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from vscl_rig.analysis.bagio import read_bag

pytestmark = pytest.mark.ros

HERE = Path(__file__).parent
VENV_BIN = Path(sys.executable).parent
PUBLISHER = HERE / "recorder_publisher.py"
DATA_TOPICS = ("/plant/state", "/plant/tip_displacement", "/tunnel/airspeed")
TYPES = {"/plant/state": "sensor_msgs/msg/JointState",
         "/plant/tip_displacement": "geometry_msgs/msg/PointStamped",
         "/tunnel/airspeed": "geometry_msgs/msg/Vector3Stamped", "/rig/config": "std_msgs/msg/String"}




class Proc:
    """A child process whose stdout lines are collected (for READY/DONE handshakes)."""

    def __init__(self, args: list[str], env, log: Path):
        self.args = args
        self.log = log
        self.file = open(log, "w")
        self.popen = subprocess.Popen(args, env=env, stdout=self.file, stderr=subprocess.STDOUT, text=True)

    def text(self) -> str:
        return self.log.read_text()

    def wait_for(self, word: str, timeout_s: float = 20.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            text = self.text()
            for line in text.splitlines():
                if line.startswith(word):
                    return line
            if self.popen.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"{self.args[:2]} never printed {word!r}; output:\n{self.text()}")

    def stop(self, sig=signal.SIGINT, timeout_s: float = 15.0) -> int:
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
            try:
                self.popen.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.popen.terminate()
                try:
                    self.popen.wait(5)
                except subprocess.TimeoutExpired:
                    self.popen.kill()
                    self.popen.wait(5)
        self.file.close()
        return self.popen.returncode


@pytest.fixture
def procs():
    started: list[Proc] = []
    yield started
    for p in reversed(started):
        p.stop()


def start_recorder(env, bag: Path, tmp_path: Path, procs, *extra):
    args = [str(VENV_BIN / "vscl-rig-recorder"), "--ros-args", "-p", f"output:={bag}", *extra]
    p = Proc(args, env, tmp_path / f"recorder_{bag.name}.log")
    procs.append(p)
    return p


def start_publisher(env, tmp_path: Path, procs, count: int, rate_hz: float, *extra):
    p = Proc([sys.executable, str(PUBLISHER), str(count), str(rate_hz), *extra], env,
             tmp_path / "publisher.log")
    procs.append(p)
    return p


def decode_with_mcap(path: Path, truncated: bool = False) -> dict[str, list]:
    """Decode every message with the independent `mcap` + `mcap_ros2` packages (not rosbags)."""
    from mcap.exceptions import EndOfFile
    from mcap.reader import make_reader
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    decoded: dict[str, list] = {}
    if not truncated:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _schema, channel, _message, msg in reader.iter_decoded_messages():
                decoded.setdefault(channel.topic, []).append(msg)
        return decoded
    # A file without footer: the stream reader yields complete records until the end of the file.
    schemas, channels, factory = {}, {}, DecoderFactory()
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Chunk):
                    continue
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels[record.channel_id]
                    decoder = factory.decoder_for("cdr", schemas[channel.schema_id])
                    assert decoder is not None, f"{channel.topic}: no CDR decoder for its schema"
                    decoded.setdefault(channel.topic, []).append(decoder(record.data))
        except EndOfFile:
            pass
    return decoded


def test_record_counts_metadata_and_independent_decoding(ros_env, tmp_path, procs):
    count = 600
    bag = tmp_path / "bag_counts"
    recorder = start_recorder(ros_env, bag, tmp_path, procs)
    publisher = start_publisher(ros_env, tmp_path, procs, count, 300.0)
    publisher.wait_for("READY", 30)
    assert publisher.wait_for("DONE", 30) == f"DONE {count}"
    assert recorder.stop(signal.SIGINT) == 0, recorder.text()
    publisher.stop()

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    listed = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    print("metadata.yaml:", {k: (v["topic_metadata"]["type"], v["message_count"]) for k, v in listed.items()})
    assert meta["storage_identifier"] == "mcap" and meta["version"] == 9
    for topic in DATA_TOPICS:
        assert listed[topic]["topic_metadata"]["type"] == TYPES[topic]
        assert listed[topic]["message_count"] == count
        assert listed[topic]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert listed["/rig/config"]["message_count"] == 1
    assert listed["/rig/config"]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert "model_sha256" in meta["custom_data"]["rig_config"]
    assert '"storage": "mcap"' in meta["custom_data"]["recorder"]

    mcap_file = bag / f"{bag.name}.mcap"
    decoded = decode_with_mcap(mcap_file)
    for topic in DATA_TOPICS:
        assert len(decoded[topic]) == count
    assert [m.position[0] for m in decoded["/plant/state"]] == [float(i) for i in range(count)]
    assert [m.point.z for m in decoded["/plant/tip_displacement"]] == [float(i) for i in range(count)]
    assert decoded["/tunnel/airspeed"][-1].header.stamp.nanosec == (count - 1) * 1_000_000 % 1_000_000_000

    contents = read_bag(bag)
    assert {t: contents.topics[t].count for t in DATA_TOPICS} == dict.fromkeys(DATA_TOPICS, count)
    assert not contents.recovered


def test_sigint_mid_stream_loses_nothing_published_before(ros_env, tmp_path, procs):
    """SIGINT right when the publisher reports its last message: everything published is in the bag."""
    count = 1500
    bag = tmp_path / "bag_sigint"
    recorder = start_recorder(ros_env, bag, tmp_path, procs)
    publisher = start_publisher(ros_env, tmp_path, procs, count, 500.0)
    publisher.wait_for("READY", 30)
    publisher.wait_for("DONE", 30)
    recorder.popen.send_signal(signal.SIGINT)  # immediately: the last messages may still be in flight
    assert recorder.stop(signal.SIGINT) == 0, recorder.text()
    contents = read_bag(bag)
    assert {t: contents.topics[t].count for t in DATA_TOPICS} == dict.fromkeys(DATA_TOPICS, count)


def test_sigkill_leaves_bag_readable_up_to_last_flushed_chunk(ros_env, tmp_path, procs):
    bag = tmp_path / "bag_sigkill"
    flush_period_s = 0.2
    recorder = start_recorder(ros_env, bag, tmp_path, procs, "-p", f"flush_period_s:={flush_period_s}")
    publisher = start_publisher(ros_env, tmp_path, procs, 0, 400.0, "--forever")
    publisher.wait_for("READY", 30)
    deadline = time.monotonic() + 30
    while "PUBLISHED 800" not in publisher.text():
        assert time.monotonic() < deadline, publisher.text()
        time.sleep(0.05)
    recorder.popen.kill()
    recorder.popen.wait(10)
    published = max(int(line.split()[1]) for line in publisher.text().splitlines()
                    if line.startswith("PUBLISHED"))
    publisher.stop()
    assert not (bag / "metadata.yaml").exists()

    contents = read_bag(bag)  # recovers the complete chunks
    print("notes:", contents.notes)
    assert contents.recovered
    for topic in DATA_TOPICS:
        values = [m.point.z if topic == "/plant/tip_displacement" else
                  (m.position[0] if topic == "/plant/state" else m.vector.x)
                  for _, m in contents.messages(topic)]
        # A gap-free prefix of what was published, losing at most ~2 flush periods (+ a stall margin).
        assert values == [float(i) for i in range(len(values))]
        lost = published - len(values)
        print(f"{topic}: published >= {published}, recovered {len(values)}, lost <= {lost}")
        assert len(values) >= 400 and lost <= 400 * (2 * flush_period_s + 0.5) + 100
    decoded = decode_with_mcap(bag / f"{bag.name}.mcap", truncated=True)
    for topic in DATA_TOPICS:
        assert len(decoded[topic]) >= contents.topics[topic].count

    # repair: a complete bag with metadata.yaml that standard readers open
    from vscl_rig.analysis.bagio import repair_bag

    repaired = tmp_path / "bag_repaired"
    repair_bag(bag, repaired)
    meta = yaml.safe_load((repaired / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert all(counts[t] == contents.topics[t].count for t in DATA_TOPICS)
    decoded = decode_with_mcap(repaired / "bag_repaired.mcap")
    assert len(decoded["/plant/state"]) == contents.topics["/plant/state"].count


def test_sqlite3_storage_and_topic_selection(ros_env, tmp_path, procs):
    count = 300
    bag = tmp_path / "bag_sqlite"
    recorder = start_recorder(ros_env, bag, tmp_path, procs, "-p", "storage:=sqlite3",
                              "-p", "topics:=[/plant/state, /tunnel/airspeed]")
    publisher = start_publisher(ros_env, tmp_path, procs, count, 300.0,
                                "--wait=/plant/state,/tunnel/airspeed")
    publisher.wait_for("READY", 30)
    publisher.wait_for("DONE", 30)
    assert recorder.stop() == 0, recorder.text()
    publisher.stop()
    assert "/plant/tip_displacement" not in recorder.text()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "sqlite3"
    assert {t["topic_metadata"]["name"] for t in meta["topics_with_message_count"]} == {
        "/plant/state", "/tunnel/airspeed"}
    assert all(t["message_count"] == count for t in meta["topics_with_message_count"])
    assert (bag / "bag_sqlite.db3").exists()
    contents = read_bag(bag)
    assert contents.topics["/plant/state"].count == count
    counts = json.loads(meta["custom_data"]["message_counts"])
    assert counts["writer_error"] is None and counts["unwritten"] == 0 and counts["lost_messages"] == 0


def test_existing_output_is_refused_with_one_line(ros_env, tmp_path):
    bag = tmp_path / "exists"
    bag.mkdir()
    result = subprocess.run([str(VENV_BIN / "vscl-rig-recorder"), "--ros-args", "-p", f"output:={bag}"],
                            env=ros_env, capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert "exists already" in result.stderr and "Traceback" not in result.stderr
