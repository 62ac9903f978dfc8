"""Writing records to ROS 2 bags and reading records from ROS 1 and ROS 2 bags.

Compression
- MCAP: zstd *chunk* compression (rosbags' storage-side compression,
  `CompressionMode.STORAGE`): the .mcap file's chunks are zstd, as `ros2 bag
  record --storage-preset-profile zstd_fast` writes; metadata.yaml then says no
  rosbag2 compression, because the storage itself handles it.
- sqlite3: rosbag2 *message* compression, zstd (`compression_mode: message`):
  each message blob is zstd-compressed; the .db3 stays a plain sqlite database
  that ROS 2's rosbag2_compression and rosbags read message by message.

Custom `sunsync_msgs` definitions are written into every bag (MCAP schemas,
sqlite3 `message_definitions`), so another machine decodes the bag without
sunsync installed.
"""

from __future__ import annotations

import enum
import multiprocessing
import os
import shutil
import uuid
from collections.abc import Iterable, Iterator
from contextlib import closing, suppress
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Literal

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime as _QosTime
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from sunsync.datasets.bags.cdr import CdrEncoder
from sunsync.datasets.bags.contract import TOPICS, make_typestore, topic_spec
from sunsync.datasets.bags.convert import bag_stamp_ns, from_ros, to_ros
from sunsync.datasets.bags.profiles import PROFILES, Decimator, RecordingProfile
from sunsync.datasets.errors import BagFormatError

if TYPE_CHECKING:
    from types import TracebackType

    from rosbags.interfaces import Connection

_ROS2_SUFFIXES: Final = (".mcap", ".db3")
_WHAT_A_BAG_IS: Final = (
    "pass a ROS 2 bag folder (with metadata.yaml), a single .mcap or .db3 file, "
    "or a ROS 1 .bag file"
)

# Latched, as tf2's static broadcaster offers it, so `ros2 bag play` republishes it.
_LATCHED_QOS: Final = Qos(
    history=QosHistory.KEEP_LAST,
    depth=1,
    reliability=QosReliability.RELIABLE,
    durability=QosDurability.TRANSIENT_LOCAL,
    deadline=_QosTime(0, 0),
    lifespan=_QosTime(0, 0),
    liveliness=QosLiveliness.AUTOMATIC,
    liveliness_lease_duration=_QosTime(0, 0),
    avoid_ros_namespace_conventions=False,
)
_LATCHED_TOPICS: Final = frozenset({"/tf_static"})


class Storage(enum.Enum):
    """ROS 2 storage plugins."""

    MCAP = "mcap"
    SQLITE3 = "sqlite3"


_PLUGIN: Final = {
    Storage.MCAP: (StoragePlugin.MCAP, CompressionMode.STORAGE),
    Storage.SQLITE3: (StoragePlugin.SQLITE3, CompressionMode.MESSAGE),
}


#: Messages sent to the background writer at a time: a few hundred kB of CDR.
_BATCH: Final = 4096


class BagWriter:
    """Writes contract records to a new ROS 2 bag folder at `path`, zstd-compressed.

    Use as a context manager. `driving` (set by the recorder, default True)
    selects the profile's driving or parked rate for each message.

    The bag is written into a hidden temporary sibling folder and renamed to
    `path` when the writer closes, so `path` never holds a half-written bag. On
    an exception inside the `with` block the bag is still finished and renamed
    (nothing written is lost) and the exception propagates.

    With `background`, the records are still checked and packed to CDR here, and a
    spawned process runs rosbags' writer (MCAP records, chunk indexes, zstd), which
    took about half of a kinematic mission's bag time (1.1 million messages for
    devon-2001), on the other core. The file is byte for byte the one written in
    process. A process that may not have children (a dask worker's) writes in process.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        storage: Storage = Storage.MCAP,
        profile: RecordingProfile = PROFILES["mission"],
        background: bool = False,
    ) -> None:
        self.path = Path(path)
        if self.path.exists() or self.path.is_symlink():
            msg = (
                f"{self.path} exists already; BagWriter does not overwrite bags. "
                "Choose a new path or remove the old bag first"
            )
            raise BagFormatError(msg)
        self.storage = storage
        self.profile = profile
        self.driving = True
        self._decimator = Decimator(profile)
        self._typestore = make_typestore()
        self._cdr = CdrEncoder()
        self._tmpdir = self.path.parent / f".{self.path.name}.writing-{uuid.uuid4().hex[:12]}"
        self._writer: Writer | _BackgroundWriter | None = None
        self._connections: dict[str, Connection] = {}
        self._closed = False
        self._background = background and not multiprocessing.current_process().daemon

    @property
    def temporary_path(self) -> Path:
        """Where the bag is being written until it is closed."""
        return self._tmpdir / self.path.name

    def open(self) -> None:
        """Create the temporary bag; `__enter__` calls this."""
        if self._writer is not None or self._closed:
            msg = f"bag writer for {self.path} was already opened"
            raise BagFormatError(msg)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._tmpdir.mkdir()
            if self._background:
                self._writer = _BackgroundWriter(self.temporary_path, self.storage)
            else:
                self._writer = _open_rosbags_writer(self.temporary_path, self.storage)
        except Exception as exc:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            msg = f"cannot create bag {self.path}: {exc}; check the folder is writable"
            raise BagFormatError(msg) from exc

    def write(self, topic: str, record: object, *, t_ns: int | None = None) -> bool:
        """Write `record` on contract `topic`; False when the profile dropped it.

        The bag stamp is `t_ns` if given, else the record's (`bag_stamp_ns`).
        Raises BagFormatError when the topic is not in the contract, the record
        is not the contract's type for it, or a field does not fit its message."""
        if self._writer is None:
            msg = f"bag {self.path} is not open; use `with BagWriter(...) as bag:`"
            raise BagFormatError(msg)
        spec = topic_spec(topic)
        if type(record) is not spec.record_type:
            msg = (
                f"topic {topic} carries {spec.record_type.__name__} records ({spec.ros_type}), "
                f"not {type(record).__name__}; one topic carries one type"
            )
            raise BagFormatError(msg)
        stamp = bag_stamp_ns(record) if t_ns is None else int(t_ns)
        if stamp is None:
            msg = (
                f"a {type(record).__name__} on {topic} has no stamp to write it at; "
                "pass t_ns= to BagWriter.write"
            )
            raise BagFormatError(msg)
        if not self._decimator.keep(topic, stamp, driving=self.driving):
            return False
        data = self._serialize(topic, spec.ros_type, record)
        if isinstance(self._writer, _BackgroundWriter):
            self._writer.write(topic, spec.ros_type, stamp, bytes(data))
        else:
            self._writer.write(self._connection(topic, spec.ros_type), stamp, data)
        return True

    def _serialize(self, topic: str, ros_type: str, record: object) -> bytes | memoryview:
        """CDR bytes: packed directly for the common record types (`cdr`), else through
        the rosbags message (`convert.to_ros`), which also says what a bad value was."""
        try:
            data = self._cdr.encode(record)
        except Exception:  # a value that does not fit: the general path says which
            data = None
        if data is not None:
            return data
        try:
            message = to_ros(record, self._typestore)
            return self._typestore.serialize_cdr(message, ros_type)
        except BagFormatError as exc:
            raise BagFormatError(f"{exc} (writing {topic} to {self.path})") from exc
        except Exception as exc:  # a value the message cannot hold (range, type)
            msg = (
                f"cannot write this {type(record).__name__} on {topic} as {ros_type}: "
                f"{exc}; check its field values fit the message's types"
            )
            raise BagFormatError(msg) from exc

    def _connection(self, topic: str, ros_type: str) -> Connection:
        conn = self._connections.get(topic)
        if conn is None:
            assert isinstance(self._writer, Writer)
            conn = _add_connection(self._writer, topic, ros_type, self._typestore)
            self._connections[topic] = conn
        return conn

    def close(self) -> None:
        """Finish the bag and move it to `path`."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        self._closed = True
        try:
            writer.close()
        except Exception as exc:
            if isinstance(writer, Writer):
                with suppress(Exception):
                    writer.abort()
            msg = (
                f"could not finish bag {self.path}: {exc}; what was written is in "
                f"{self.temporary_path}"
            )
            raise BagFormatError(msg) from exc
        if self.path.exists():
            msg = (
                f"{self.path} appeared while the bag was being written; not overwriting it. "
                f"The new bag is at {self.temporary_path}"
            )
            raise BagFormatError(msg)
        try:
            self.temporary_path.rename(self.path)
            self._tmpdir.rmdir()
        except OSError as exc:
            msg = (
                f"could not move the finished bag to {self.path}: {exc}; it is at "
                f"{self.temporary_path}"
            )
            raise BagFormatError(msg) from exc

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> Literal[False]:
        if exc is None:
            self.close()
        else:
            try:
                self.close()
            except BagFormatError as close_exc:
                # Keep the original exception; say where the data went.
                exc.add_note(str(close_exc))
        return False


def _open_rosbags_writer(path: Path, storage: Storage) -> Writer:
    plugin, compression = _PLUGIN[storage]
    writer = Writer(path, version=Writer.VERSION_LATEST, storage_plugin=plugin)
    writer.set_compression(compression, CompressionFormat.ZSTD)
    writer.open()
    return writer


def _add_connection(writer: Writer, topic: str, ros_type: str, typestore: Any) -> Connection:
    qos = [_LATCHED_QOS] if topic in _LATCHED_TOPICS else []
    return writer.add_connection(topic, ros_type, typestore=typestore, offered_qos_profiles=qos)


class _BackgroundWriter:
    """rosbags' writer in a spawned process, fed batches of (topic, type, stamp, CDR)."""

    def __init__(self, path: Path, storage: Storage) -> None:
        self.path = path
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(
            target=_write_in_background, args=(child, str(path), storage.value), daemon=True
        )
        self._process.start()
        child.close()
        self._batch: list[tuple[str, str, int, bytes]] = []

    def write(self, topic: str, ros_type: str, stamp: int, data: bytes) -> None:
        self._batch.append((topic, ros_type, stamp, data))
        if len(self._batch) >= _BATCH:
            self._send(self._batch)
            self._batch = []

    def _send(self, batch: list[tuple[str, str, int, bytes]] | None) -> None:
        try:
            self._conn.send(batch)
        except OSError:  # the writer process is gone: close() says why
            self.close()
            raise

    def close(self) -> None:
        """Flush, finish the bag and stop the process; raise with its error if it failed."""
        if self._process.is_alive():
            with suppress(OSError):
                if self._batch:
                    self._conn.send(self._batch)
                self._conn.send(None)
        self._batch = []
        status, detail = "error", f"the writer process exited with {self._process.exitcode}"
        with suppress(EOFError, OSError):
            status, detail = self._conn.recv()
        self._process.join()
        self._conn.close()
        if status != "ok":
            msg = (
                f"the writer process of bag {self.path} failed ({detail}); what it wrote "
                "is there. Write the bag again (BagWriter without background writes in process)"
            )
            raise BagFormatError(msg)


def _write_in_background(conn: Any, path: str, storage: str) -> None:
    """The writer process: open the bag, write every batch received until None, close,
    and answer ("ok", "") or ("error", what went wrong)."""
    writer = None
    try:
        writer = _open_rosbags_writer(Path(path), Storage(storage))
        typestore = make_typestore()
        connections: dict[str, Connection] = {}
        while (batch := conn.recv()) is not None:
            for topic, ros_type, stamp, data in batch:
                c = connections.get(topic)
                if c is None:
                    c = connections[topic] = _add_connection(writer, topic, ros_type, typestore)
                writer.write(c, stamp, data)
        writer.close()
    except Exception as exc:  # reported to the recorder, which raises it
        if writer is not None:
            with suppress(Exception):
                writer.close()
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    else:
        conn.send(("ok", ""))


def bag_paths(path: str | os.PathLike[str]) -> list[Path]:
    """The paths AnyReader opens for `path`; BagFormatError when it is not a bag."""
    p = Path(path)
    if not p.exists():
        msg = f"bag {p} does not exist; {_WHAT_A_BAG_IS}"
        raise BagFormatError(msg)
    if p.is_dir():
        if (p / "metadata.yaml").is_file():
            return [p]
        # A folder whose metadata.yaml was lost: read its single storage file.
        files = [f for f in sorted(p.iterdir()) if f.suffix in _ROS2_SUFFIXES and f.is_file()]
        if len(files) == 1:
            return files
        msg = f"{p} is a folder without metadata.yaml, so not a ROS 2 bag; {_WHAT_A_BAG_IS}"
        raise BagFormatError(msg)
    elif p.suffix not in (*_ROS2_SUFFIXES, ".bag"):
        msg = f"{p} is not a bag (suffix {p.suffix!r}); {_WHAT_A_BAG_IS}"
        raise BagFormatError(msg)
    return [p]


def open_reader(path: str | os.PathLike[str]) -> AnyReader:
    """An opened AnyReader on `path` (close it, e.g. with `contextlib.closing`);
    ROS 1 and ROS 2 alike, types from the bag's own definitions, falling back
    to ROS 2 Jazzy plus sunsync_msgs for bags that carry none."""
    paths = bag_paths(path)
    try:
        reader = AnyReader(paths, default_typestore=make_typestore())
        reader.open()
    except Exception as exc:
        detail = " ".join(str(exc).split())  # one line, for the CLI
        msg = f"cannot read bag {paths[0]} ({detail}); it is corrupt or not a bag: {_WHAT_A_BAG_IS}"
        raise BagFormatError(msg) from exc
    return reader


def read_records(
    path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> Iterator[tuple[str, int, Any]]:
    """(topic, bag stamp ns, record) for every message of `path` in time order.

    Contract topics carrying the contract's type decode to records; any other
    topic yields the decoded rosbags message object. `topics` restricts to those
    topics (None: all). The bag is opened here, so a missing, unreadable or
    corrupt bag raises BagFormatError (naming the path) at the call; a message
    that does not decode raises it during iteration."""
    reader = open_reader(path)
    return _iter_records(reader, topics)


def read_messages(
    reader: AnyReader, topics: Iterable[str] | None = None
) -> Iterator[tuple[Connection, int, Any]]:
    """(connection, bag stamp ns, decoded rosbags message) for the messages of `topics`
    (None: all) of an opened reader (`open_reader`), in time order, whatever the topic is
    called: for callers that map topics to records themselves (a topic map). A storage
    error (a truncated or corrupt file) or a message that does not decode raises
    BagFormatError naming the bag."""
    wanted = None if topics is None else set(topics)
    connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
    if not connections:
        return
    where = reader.paths[0]
    for conn, stamp, raw in _messages(reader, connections):
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as exc:
            text = f"cannot decode a {conn.msgtype} on {conn.topic} in bag {where}: {exc}"
            raise BagFormatError(text) from exc
        yield conn, stamp, msg


def _iter_records(
    reader: AnyReader, topics: Iterable[str] | None
) -> Iterator[tuple[str, int, Any]]:
    with closing(reader):
        where = reader.paths[0]
        for conn, stamp, msg in read_messages(reader, topics):
            spec = TOPICS.get(conn.topic)
            if spec is None or spec.ros_type != conn.msgtype:
                yield conn.topic, stamp, msg
                continue
            try:
                record = from_ros(msg, spec.record_type, stamp)
            except BagFormatError as exc:
                text = f"{exc} (topic {conn.topic} at {stamp} ns in bag {where})"
                raise BagFormatError(text) from exc
            yield conn.topic, stamp, record


def _messages(
    reader: AnyReader, connections: list[Connection]
) -> Iterator[tuple[Connection, int, bytes]]:
    """reader.messages with storage errors turned into BagFormatError."""
    iterator = reader.messages(connections=connections)
    while True:
        try:
            item = next(iterator)
        except StopIteration:
            return
        except Exception as exc:
            detail = " ".join(str(exc).split())  # one line, for the CLI
            text = f"cannot read bag {reader.paths[0]}: {detail}; the bag may be truncated"
            raise BagFormatError(text) from exc
        yield item
