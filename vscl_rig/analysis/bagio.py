"""rosbag2 bag input/output with ``rosbags`` (no ROS imports): incremental writing, reading, repair.

Bag layout (what :class:`IncrementalBagWriter` and the recorder write)::

    BAG/                      rosbag2 directory (writer version 9 = Jazzy)
      metadata.yaml           topics with type, serialization format, offered QoS, message counts;
                              custom_data: recorder parameters and the /rig/config JSON
      BAG.mcap                MCAP, profile ros2, one schema (ros2msg definition) per message type,
                              small chunks (closed at every flush), chunk and message indexes

Crash safety. The ``rosbags`` MCAP writer keeps the open chunk in memory (until 1 MiB) and writes the
summary and the footer only on ``close()``: after SIGKILL the file has no footer, which ``rosbags`` and
the seeking ``mcap`` reader refuse (``File end magic is invalid``). :meth:`IncrementalBagWriter.flush`
therefore closes the chunk and flushes the file, so every flushed chunk is complete on disk, and
:func:`read_bag` recovers such a truncated file: it keeps the longest prefix of complete records
(schemas, channels and chunks all live in the data section, so the prefix is self-describing),
appends a DataEnd record and a footer without summary, and reads that copy. :func:`repair_bag` writes
the recovered bag back (with a proper summary and ``metadata.yaml``) so that ``ros2 bag info``,
Foxglove and PlotJuggler open it.
"""

from __future__ import annotations

import json
import os
import struct
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, cast

from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader, ReaderError, Writer, WriterError
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore

from vscl_rig.errors import BagError

MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_CHUNK, _OP_DATA_END = 0x01, 0x02, 0x06, 0x0F
ROSBAG2_VERSION: Final = 9  # Jazzy writes rosbag2 version 9

_TYPESTORE = None


def typestore():
    """The rosbags typestore of ROS 2 Jazzy (built once)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


# ---------------------------------------------------------------------------------------- writing
class IncrementalBagWriter:
    """A rosbag2 writer (``rosbags``) that can be flushed so that a killed process leaves a usable bag.

    Parameters
    ----------
    path : path of the bag directory to create (must not exist)
    storage : ``"mcap"`` (default) or ``"sqlite3"``
    """

    def __init__(self, path: str | os.PathLike, storage: str = "mcap") -> None:
        plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
        if storage not in plugins:
            raise BagError(f"storage: expected one of {sorted(plugins)}, got {storage!r}")
        self.path = Path(path)
        self.storage = storage
        if self.path.exists():
            raise BagError(f"output: bag directory {str(self.path)!r} exists already (not overwriting)")
        try:
            self._writer = Writer(self.path, version=ROSBAG2_VERSION, storage_plugin=plugins[storage])
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"output: cannot create bag {str(self.path)!r} ({exc})") from exc
        if storage == "sqlite3":
            self._reopen_sqlite_for_any_thread()
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}
        self._last_timestamp_ns = 0
        self.closed = False

    def _reopen_sqlite_for_any_thread(self) -> None:
        """Replace the sqlite3 connection of ``rosbags``' storage by one usable from any thread.

        ``sqlite3.connect`` refuses use from another thread than its creator by default, and the
        recorder creates the bag on its take thread but writes from its writer thread (the caller
        serialises every call, which is what sqlite3 needs with ``check_same_thread=False``). The
        schema the storage created is committed first; reaches into ``rosbags``' ``conn`` and
        ``cursor`` (checked against rosbags 0.11).
        """
        import sqlite3

        # open() has set the storage; its protocol type names neither conn nor cursor
        storage = cast(Sqlite3Writer, self._writer.storage)
        storage.conn.commit()
        storage.conn.close()
        storage.conn = sqlite3.connect(f"file:{storage.path}", uri=True, check_same_thread=False)
        storage.cursor = storage.conn.cursor()

    def has_type(self, msgtype: str) -> bool:
        """Whether the Jazzy typestore knows ``msgtype`` (its definition can be embedded)."""
        return msgtype in typestore().fielddefs

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence = ()) -> None:
        """Register a topic: its type's full message definition goes into the bag (decodable anywhere).

        Parameters
        ----------
        topic : topic name
        msgtype : ROS 2 type name, e.g. ``"sensor_msgs/msg/JointState"``
        offered_qos : ``rosbags.interfaces.Qos`` profiles of the publishers (for ``ros2 bag play``)
        """
        if topic in self._connections:
            return
        if not self.has_type(msgtype):
            raise BagError(f"topic {topic!r}: message type {msgtype!r} is not in the Jazzy typestore")
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=typestore(), offered_qos_profiles=list(offered_qos)
        )
        self.counts[topic] = 0

    def write(self, topic: str, data: bytes, timestamp_ns: int) -> None:
        """Append one CDR-serialized message. Time stamps are made non-decreasing (MCAP readers that
        scan an unindexed file need time order)."""
        timestamp_ns = max(int(timestamp_ns), self._last_timestamp_ns)
        self._last_timestamp_ns = timestamp_ns
        self._writer.write(self._connections[topic], timestamp_ns, data)
        self.counts[topic] += 1

    def set_custom_data(self, key: str, value: str) -> None:
        """Store a string in ``metadata.yaml`` ``custom_data`` (written on close)."""
        self._writer.set_custom_data(key, str(value))

    def flush(self) -> None:
        """Make everything written so far durable against SIGKILL of this process.

        MCAP: close the open chunk (writing its message index) and flush the file. sqlite3: commit.
        These reach into ``rosbags``' storage objects (``close_chunk``, ``bio``, ``conn``), which its
        public API does not offer; checked against rosbags 0.11.
        """
        storage = self._writer.storage
        if storage is None:
            return
        # the storage's protocol type names none of these: the plugin chosen in __init__ is known
        if self.storage == "mcap":
            mcap = cast(McapWriter, storage)
            if mcap.chunk.msgs:  # only chunks with messages (schemas/channels wait for the next one)
                mcap.close_chunk()
            mcap.bio.flush()
        else:
            cast(Sqlite3Writer, storage).conn.commit()

    def close(self) -> None:
        """Write the MCAP summary/footer and ``metadata.yaml``."""
        if not self.closed:
            self.closed = True
            self._writer.close()


# ---------------------------------------------------------------------------------------- reading
@dataclass
class TopicInfo:
    name: str
    msgtype: str
    count: int


@dataclass
class BagContents:
    """Messages of a bag, raw (CDR bytes) per topic, with the bag's topic table.

    Attributes
    ----------
    path : the bag as given
    topics : every topic of the bag with type and message count
    raw : topic -> list of (log time ns, CDR bytes), only for the topics asked for
    custom_data : metadata.yaml custom_data (empty for a recovered bag)
    recovered : True when the bag had no footer / no metadata.yaml and was read up to its last
        complete chunk
    notes : human-readable remarks (e.g. how many bytes of a truncated file were dropped)
    """

    path: Path
    topics: dict[str, TopicInfo]
    raw: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    custom_data: dict[str, str] = field(default_factory=dict)
    recovered: bool = False
    notes: list[str] = field(default_factory=list)

    def messages(self, topic: str) -> list[tuple[int, Any]]:
        """Deserialised messages of ``topic`` as (log time ns, rosbags message object).

        The message class follows the topic's type, known only when the bag is read (hence ``Any``).
        """
        if topic not in self.topics:
            raise BagError(f"bag {str(self.path)!r} has no topic {topic!r} (topics: {sorted(self.topics)})")
        msgtype = self.topics[topic].msgtype
        store = typestore()
        try:
            return [(t, store.deserialize_cdr(data, msgtype)) for t, data in self.raw.get(topic, [])]
        except Exception as exc:  # a corrupted message body: any decoding error
            raise BagError(f"bag {str(self.path)!r}: topic {topic!r}: undecodable message ({exc})") from exc


def _find_storage_file(path: Path) -> Path | None:
    for pattern in ("*.mcap", "*.db3"):
        files = sorted(path.glob(pattern))
        if files:
            return files[0]
    return None


def mcap_complete_prefix(data: bytes) -> tuple[int, bool]:
    """Length of the longest prefix of an MCAP file made of complete records.

    Returns
    -------
    (length, has_footer) : byte length of the complete-record prefix of the data section (before
        any DataEnd/Footer record) and whether a footer record was found.
    """
    if not data.startswith(MCAP_MAGIC):
        raise BagError("file magic is not MCAP")
    pos = len(MCAP_MAGIC)
    good = pos
    while pos + 9 <= len(data):
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        end = pos + 9 + length
        if end > len(data):
            break
        if op in (_OP_DATA_END, _OP_FOOTER):
            return good, op == _OP_FOOTER or data.endswith(MCAP_MAGIC)
        if op == 0 or op > 0x10:  # not an MCAP opcode: garbage from here on
            break
        pos = good = end
    return good, False


def _footerless_copy(src: Path, dst: Path) -> int:
    """Write ``dst`` = complete-record prefix of ``src`` + DataEnd + Footer (no summary) + magic.

    Returns the number of bytes of ``src`` that were dropped (an incomplete trailing record)."""
    data = src.read_bytes()
    prefix, _ = mcap_complete_prefix(data)
    if prefix <= len(MCAP_MAGIC) or data[len(MCAP_MAGIC)] != _OP_HEADER:
        raise BagError(f"{str(src)!r} has no complete MCAP header record")
    with open(dst, "wb") as out:
        out.write(data[:prefix])
        out.write(struct.pack("<BQI", _OP_DATA_END, 4, 0))
        out.write(struct.pack("<BQQQI", _OP_FOOTER, 20, 0, 0, 0))  # summary_start = 0: no summary
        out.write(MCAP_MAGIC)
    return len(data) - prefix


def _read_with_rosbags(path: Path, topics: Iterable[str] | None, bag: BagContents) -> None:

    wanted = None if topics is None else set(topics)
    with Reader(path) as reader:
        for conn in reader.connections:
            info = bag.topics.get(conn.topic)
            if info is None:
                bag.topics[conn.topic] = TopicInfo(conn.topic, conn.msgtype, 0)
        selected = [c for c in reader.connections if wanted is None or c.topic in wanted]
        counts: dict[str, int] = {name: 0 for name in bag.topics}
        for conn, timestamp, data in reader.messages(connections=selected):
            bag.raw.setdefault(conn.topic, []).append((timestamp, bytes(data)))
        for conn in reader.connections:
            counts[conn.topic] += conn.msgcount
        for name, count in counts.items():
            bag.topics[name].count = count
        if not bag.recovered:
            bag.custom_data = dict(getattr(reader, "custom_data", None) or _custom_data(reader))
        for name in wanted or ():
            bag.raw.setdefault(name, [])


def _custom_data(reader) -> dict:
    try:
        return dict(reader.storage.metadata.custom or {})
    except AttributeError:
        return {}


def read_bag(path: str | os.PathLike, topics: Iterable[str] | None = None) -> BagContents:
    """Read a rosbag2 bag (directory, ``.mcap`` or ``.db3`` file) written by the recorder or any ROS 2.

    A bag without ``metadata.yaml`` or an MCAP file without footer (recorder killed) is recovered up to
    its last complete chunk (``recovered`` is set and ``notes`` says so).

    Parameters
    ----------
    path : bag directory or storage file
    topics : topics whose messages to load (None: all)

    Raises
    ------
    BagError : missing path, unreadable / corrupted / truncated-beyond-recovery bag
    """

    path = Path(path)
    if not path.exists():
        raise BagError(f"bag {str(path)!r} does not exist")
    bag = BagContents(path=path, topics={})
    storage_file = _find_storage_file(path) if path.is_dir() else path
    if storage_file is None:
        raise BagError(f"bag {str(path)!r}: no .mcap or .db3 file in the directory")
    has_metadata = path.is_dir() and (path / "metadata.yaml").exists()
    try:
        _read_with_rosbags(path if has_metadata else storage_file, topics, bag)
        if not has_metadata and path.is_dir():
            bag.notes.append("no metadata.yaml (recorder killed?): read the storage file directly")
            bag.recovered = True
        return bag
    except (ReaderError, FileNotFoundError) as exc:
        first_error: Exception = exc
    except Exception as exc:  # a corrupted file can fail anywhere in the parser
        first_error = exc
    if storage_file.suffix != ".mcap":
        raise BagError(f"bag {str(path)!r} is unreadable ({first_error})")
    return _recover_truncated_mcap(path, storage_file, topics, first_error)


def _recover_truncated_mcap(path: Path, storage_file: Path, topics: Iterable[str] | None,
                            first_error: Exception) -> BagContents:
    """The complete chunks of an MCAP file without footer (``recovered`` set, a note says what was
    dropped); BagError when the file has its footer (damaged, not truncated: never read in part) or no
    chunk is complete."""
    with open(storage_file, "rb") as f:
        f.seek(max(0, storage_file.stat().st_size - len(MCAP_MAGIC)))
        complete_file = f.read() == MCAP_MAGIC
    if complete_file:  # it has its footer: damaged, not truncated -- do not silently read a part
        raise BagError(f"bag {str(path)!r} is corrupted ({first_error})")
    bag = BagContents(path=path, topics={}, recovered=True)
    with tempfile.TemporaryDirectory(prefix="vscl_rig_bag_") as tmp:
        copy = Path(tmp) / "recovered.mcap"
        try:
            dropped = _footerless_copy(storage_file, copy)
            _read_with_rosbags(copy, topics, bag)
        except BagError as exc:
            raise BagError(f"bag {str(path)!r} is unreadable ({first_error}; recovery: {exc})") from exc
        except Exception as exc:
            raise BagError(
                f"bag {str(path)!r} is corrupted ({first_error}; recovery failed: {exc})"
            ) from exc
    n = sum(t.count for t in bag.topics.values())
    if n == 0:
        raise BagError(f"bag {str(path)!r} is truncated or corrupted: no complete chunk could be recovered "
                       f"({first_error})")
    bag.notes.append(
        f"{storage_file.name} has no MCAP footer (recorder killed?): recovered {n} messages up to the "
        f"last complete chunk, dropped {dropped} trailing bytes"
    )
    return bag


def repair_bag(path: str | os.PathLike, output: str | os.PathLike) -> BagContents:
    """Rewrite a (possibly truncated) bag as a complete one at ``output`` (new directory).

    The result has an MCAP summary and ``metadata.yaml`` and opens in ``ros2 bag info``, Foxglove and
    PlotJuggler. Returns the contents that were read.
    """
    bag = read_bag(path)
    writer = IncrementalBagWriter(output, "mcap")
    merged = sorted(
        ((t, topic, data) for topic, items in bag.raw.items() for t, data in items), key=lambda x: x[0]
    )
    for topic, info in bag.topics.items():
        if writer.has_type(info.msgtype):
            writer.add_topic(topic, info.msgtype)
    for t, topic, data in merged:
        if topic in writer.counts:
            writer.write(topic, data, t)
    for key, value in bag.custom_data.items():
        writer.set_custom_data(key, value)
    writer.set_custom_data("repaired_from", json.dumps({"path": str(path), "notes": bag.notes}))
    writer.close()
    return bag
