"""Point cloud files in and out: ``load_cloud`` and ``save_cloud``.

Formats, chosen by the (case-insensitive) extension:

- ``.pcd`` (ascii, binary, binary_compressed) and ``.ply`` (ascii, binary):
  through PCL in the C++ core, which checks the header and body size first.
- ``.npy``: a numeric array of shape (N, 3) or (N, >=3), or a structured
  array with fields ``x``, ``y``, ``z``; object arrays are refused
  (``allow_pickle=False``).
- ``.xyz``, ``.txt``, ``.csv``: text with x y z in the first three columns,
  separated by whitespace or commas; ``#`` starts a comment; one header line
  (e.g. ``x,y,z``) may come first; further columns are ignored.
- ROS bags, read with the pure-Python ``rosbags`` package (no ROS install):
  a ROS 1 ``.bag`` file, a ROS 2 bag folder (holding ``metadata.yaml`` and
  sqlite3 or mcap storage) or a single ``.mcap`` file.  The clouds are the
  ``sensor_msgs/msg/PointCloud2`` messages of one topic (``topic=``; needed
  when the bag has several PointCloud2 topics), all of them merged (they
  must share one ``header.frame_id``) or one picked by ``index=``.  x/y/z
  may be any PointField numeric type at any offset, with any
  ``point_step``/``row_step``, organised (height > 1) or not, little or big
  endian.
- ``.las``, ``.laz``: through ``laspy`` (``lazrs`` decompresses LAZ); x/y/z
  are the scaled integers, X * scale + offset, computed in float64.

Coordinates come back exactly as stored (the file's or message's frame,
metres by convention), as a C-contiguous float64 array of shape (N, 3).
Rows holding NaN or Inf are kept (a PointCloud2 with ``is_dense`` false
keeps its NaN points); :func:`mmnav.build_map` drops and counts them.

Errors: a missing file raises ``FileNotFoundError``; anything else wrong
(a directory that is not a ROS 2 bag, an empty or truncated file, a
malformed header, missing x/y/z, too few columns, non-numeric text, an
unsupported extension, a corrupt bag, a missing or ambiguous topic, an
index out of range) raises ``ValueError`` whose message names the file and
the problem.  Nothing is printed.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import re
import struct
from pathlib import Path
from typing import Any, Iterator, Optional, Union

import numpy as np

from . import _core

PathLike = Union[str, "os.PathLike[str]"]

#: Extensions load_cloud understands (a ROS 2 bag folder needs none).
CLOUD_EXTENSIONS = (".pcd", ".ply", ".npy", ".xyz", ".txt", ".csv", ".bag", ".mcap", ".las", ".laz")
#: Extensions save_cloud writes.
SAVE_EXTENSIONS = (".pcd", ".ply", ".npy", ".xyz", ".txt", ".csv")
_BAG_EXTENSIONS = (".bag", ".mcap")
_LAS_EXTENSIONS = (".las", ".laz")
_ROS2_BAG_FOLDER = "ROS 2 bag folder"
_TEXT_EXTENSIONS = (".xyz", ".txt", ".csv")
_PCD_ENCODINGS = ("ascii", "binary", "binary_compressed")
_PRECISIONS = ("float32", "float64")
_SPLIT = re.compile(r"[,\s]+")


class _CloudFileError(ValueError):
    """A problem with the input that this module found and described itself."""


def _fail(path: str, what: str) -> ValueError:
    return _CloudFileError(f"cloud file '{path}': {what}")


def _fspath(path: PathLike) -> str:
    """``os.fspath(path)``, refusing an embedded NUL (C++ would silently cut the name there)."""
    p = os.fspath(path)
    if isinstance(p, bytes):
        p = os.fsdecode(p)
    if "\0" in p:
        raise ValueError(f"cloud file path must not contain a NUL byte, got {p!r}")
    return p


def _check_input_file(path: str) -> str:
    """Existence and kind checks shared by every format; returns the extension
    (or ``_ROS2_BAG_FOLDER`` for a directory holding ``metadata.yaml``)."""
    if not os.path.exists(path):
        raise FileNotFoundError(f"cloud file not found: '{path}'")
    if os.path.isdir(path):
        if os.path.isfile(os.path.join(path, "metadata.yaml")):
            return _ROS2_BAG_FOLDER
        raise _fail(path, "is a directory, not a file (a ROS 2 bag folder holds metadata.yaml)")
    if not os.path.isfile(path):
        raise _fail(path, "is not a regular file")
    ext = Path(path).suffix.lower()
    if ext not in CLOUD_EXTENSIONS:
        raise _fail(path, f"unsupported extension '{ext}' (supported: {', '.join(CLOUD_EXTENSIONS)}, "
                          f"or a ROS 2 bag folder)")
    if os.path.getsize(path) == 0:
        raise _fail(path, "file is empty (0 bytes)")
    return ext


def load_cloud(path: PathLike, *, topic: Optional[str] = None, index: Optional[int] = None) -> np.ndarray:
    """Load a point cloud file as a float64 array of shape (N, 3) [m].

    ``topic`` and ``index`` apply to ROS bags only: the PointCloud2 topic
    (default: the bag's only one) and the message on it (default None: all
    merged; an int picks one, negative counts from the end).  See the module
    docstring for the formats and errors.  A well-formed file holding zero
    points gives an array of shape (0, 3).
    """
    p = _fspath(path)
    ext = _check_input_file(p)
    is_bag = ext in _BAG_EXTENSIONS or ext == _ROS2_BAG_FOLDER
    if not is_bag and (topic is not None or index is not None):
        raise _fail(p, "topic= and index= apply to ROS bags (.bag, .mcap, a ROS 2 bag folder) only")
    if is_bag:
        return _load_bag(p, ext, topic, index)
    if ext in _LAS_EXTENSIONS:
        return _load_las(p)
    if ext in (".pcd", ".ply"):
        return _load_with_pcl(p)
    if ext == ".npy":
        return _load_npy(p)
    return _load_text(p)


def _load_with_pcl(path: str) -> np.ndarray:
    """PCD/PLY through the C++ core; a message holding the file's non-UTF-8
    bytes becomes a ValueError with those bytes escaped."""
    try:
        pts = _core.read_cloud(path)
    except UnicodeDecodeError as exc:
        raw = exc.object if isinstance(exc.object, bytes) else bytes(exc.object)
        text = raw.decode("utf-8", "backslashreplace")
        prefix = f"cloud file '{path}': "
        raise _fail(path, text[len(prefix):] if text.startswith(prefix) else text) from None
    return np.ascontiguousarray(pts, dtype=np.float64)


def _as_float64(arr: np.ndarray) -> np.ndarray:
    """C-contiguous float64 copy; a float32 signalling NaN becomes a quiet NaN without a RuntimeWarning."""
    with np.errstate(invalid="ignore"):
        return np.ascontiguousarray(arr, dtype=np.float64)


def _load_npy(path: str) -> np.ndarray:
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:  # object arrays, corrupt header
        raise _fail(path, f"not a readable numeric .npy array ({exc})") from None
    except (OSError, EOFError) as exc:  # truncated data, bad magic
        raise _fail(path, f"not a readable .npy file ({exc})") from None
    except Exception as exc:  # numpy's header parser also raises tokenize/syntax errors on a garbled header
        raise _fail(path, f"not a readable .npy file ({type(exc).__name__}: {exc})") from None
    if not isinstance(arr, np.ndarray):
        raise _fail(path, "holds several arrays (.npz?); save one (N, 3) array")
    if arr.dtype.names is not None:
        missing = [n for n in ("x", "y", "z") if n not in arr.dtype.names]
        if missing:
            raise _fail(path, f"structured array has no field(s) {missing} (fields: {list(arr.dtype.names)})")
        cols = [arr[n] for n in ("x", "y", "z")]
        if arr.ndim != 1 or any(c.ndim != 1 or c.dtype.kind not in "iuf" for c in cols):
            raise _fail(path, "structured array fields x, y, z must be numeric scalars in a 1-D array")
        return _as_float64(np.stack(cols, axis=1))
    if arr.dtype.kind not in "iuf":
        raise _fail(path, f"array dtype must be integer or float, got {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise _fail(path, f"array shape must be (N, 3) or (N, >=3), got {arr.shape}")
    return _as_float64(arr[:, :3])


def _parse_row(tokens: list[str]) -> list[float] | None:
    try:
        return [float(t) for t in tokens[:3]]
    except ValueError:
        return None


def _parse_table_fast(text: str) -> np.ndarray | None:
    """The common case in one vectorised conversion: no comments, the same
    number (>= 3) of numeric columns on every line, an optional header line.
    Returns None when the text is anything else (the caller then parses line
    by line and reports the first bad line)."""
    if "#" in text:
        return None
    lines = [ln for ln in text.replace(",", " ").splitlines() if ln.strip()]
    if not lines:
        return None
    counts = {len(ln.split()) for ln in lines[1:]} or {len(lines[0].split())}
    if len(counts) != 1:
        return None
    ncols = counts.pop()
    if ncols < 3:
        return None
    first = lines[0].split()
    if len(first) == ncols and _parse_row(first) is not None:
        body = lines
    elif len(lines) > 1 and _parse_row(first) is None and len(first) >= 3:
        body = lines[1:]  # a header line
    else:
        return None
    try:
        values = np.array(" ".join(body).split(), dtype=np.float64)
    except ValueError:  # a non-numeric value somewhere (perhaps in an extra column)
        return None
    return np.ascontiguousarray(values.reshape(len(body), ncols)[:, :3])


def _load_text(path: str) -> np.ndarray:
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except UnicodeDecodeError:
        raise _fail(path, "is not UTF-8 text (a binary file with a text extension?)") from None
    fast = _parse_table_fast(text)
    if fast is not None:
        return fast
    # Line by line: slower, but names the first bad line.
    rows: list[list[float]] = []
    first = True
    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = [t for t in _SPLIT.split(line) if t]
        if len(tokens) < 3:
            raise _fail(path, f"line {line_no} has {len(tokens)} column(s), x y z need 3: '{line[:60]}'")
        values = _parse_row(tokens)
        if values is None:
            if first:  # one header line of column names is allowed
                first = False
                continue
            raise _fail(path, f"line {line_no}: x y z must be numbers, got '{' '.join(tokens[:3])[:60]}'")
        first = False
        rows.append(values)
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


# --------------------------------------------------------------------------- ROS bags
_POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
#: PointField datatype -> numpy type code (sensor_msgs/PointField INT8 = 1 ... FLOAT64 = 8).
_POINTFIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


@contextlib.contextmanager
def _quiet_logger(name: str) -> Iterator[None]:
    """Silence the named library logger (and its children) while the block runs:
    what it would report reaches the caller as the ValueError instead."""
    logger = logging.getLogger(name)
    was = logger.disabled
    logger.disabled = True
    try:
        yield
    finally:
        logger.disabled = was


def _library_failure(path: str, what: str, exc: BaseException) -> ValueError:
    """The ValueError for an exception that a reading library raised on the file."""
    if isinstance(exc, MemoryError):
        return _fail(path, f"is not a readable {what} (MemoryError: a length in it asks for more memory than "
                           f"is free: a corrupt file, or one too large for this machine)")
    return _fail(path, f"is not a readable {what} ({type(exc).__name__}: {exc})")


def _rosbags_reader(path: str) -> Any:
    """``rosbags.highlevel.AnyReader``, or a ValueError saying what to install."""
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        raise _fail(path, "reading ROS bags needs the 'rosbags' package: pip install rosbags") from None
    return AnyReader


@functools.lru_cache(maxsize=1)
def _ros2_typestore() -> Any:
    """Message definitions for bags that carry none (ROS 2 bags recorded before Iron)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _load_bag(path: str, kind: str, topic: Optional[str], index: Optional[int]) -> np.ndarray:
    """The PointCloud2 messages of one topic of a ROS 1/ROS 2 bag, as (N, 3) float64 [m].

    ``kind``: ".bag", ".mcap" or ``_ROS2_BAG_FOLDER``."""
    any_reader = _rosbags_reader(path)
    _check_bag_name(path, kind)
    if topic is not None and not isinstance(topic, str):
        raise ValueError(f"topic must be a string or None, got {topic!r}")
    if index is not None and (isinstance(index, bool) or not isinstance(index, (int, np.integer))):
        raise ValueError(f"index must be an int or None, got {index!r}")
    try:
        with _quiet_logger("rosbags"), any_reader([Path(path)], default_typestore=_ros2_typestore()) as reader:
            name, conns = _cloud_topic(path, reader, topic)
            clouds = _topic_clouds(path, reader, name, conns, index)
    except _CloudFileError:
        raise
    except Exception as exc:  # rosbags' reader errors, apsw/sqlite errors on a damaged database
        raise _library_failure(path, "ROS bag", exc) from None
    frames = sorted({frame for frame, _ in clouds})
    if len(frames) > 1:
        raise _fail(path, f"the {len(clouds)} messages on topic '{name}' are in different frames {frames}; "
                          f"pick one with index=")
    return clouds[0][1] if len(clouds) == 1 else np.concatenate([xyz for _, xyz in clouds])


def _check_bag_name(path: str, kind: str) -> None:
    """rosbags tells a ROS 1 bag from a ROS 2 one by the exact suffix '.bag', and an MCAP file by '.mcap'."""
    suffix = Path(path).suffix
    if kind in _BAG_EXTENSIONS and suffix != kind:
        raise _fail(path, f"rosbags reads a '{kind}' file only with the suffix in lower case; rename it")
    if kind == _ROS2_BAG_FOLDER and suffix == ".bag":
        raise _fail(path, "is a ROS 2 bag folder named '.bag', which rosbags takes for a ROS 1 bag; rename it")


def _topic_list(reader: Any) -> str:
    topics = reader.topics
    if not topics:
        return "the bag holds no topics"
    return "topics: " + ", ".join(f"{n} ({info.msgtype})" for n, info in sorted(topics.items()))


def _cloud_topic(path: str, reader: Any, topic: Optional[str]) -> tuple[str, list[Any]]:
    """The chosen PointCloud2 topic and its connections."""
    topics = reader.topics
    if topic is None:
        clouds = sorted(n for n, info in topics.items() if info.msgtype == _POINTCLOUD2)
        if not clouds:
            raise _fail(path, f"has no {_POINTCLOUD2} topic ({_topic_list(reader)})")
        if len(clouds) > 1:
            raise _fail(path, f"has {len(clouds)} {_POINTCLOUD2} topics {clouds}; choose one with topic=")
        topic = clouds[0]
    elif topic not in topics:
        raise _fail(path, f"has no topic '{topic}' ({_topic_list(reader)})")
    elif topics[topic].msgtype != _POINTCLOUD2:
        raise _fail(path, f"topic '{topic}' holds {topics[topic].msgtype}, not {_POINTCLOUD2}")
    return topic, [c for c in reader.connections if c.topic == topic]


def _topic_clouds(path: str, reader: Any, topic: str, conns: list[Any],
                  index: Optional[int]) -> list[tuple[str, np.ndarray]]:
    """(frame_id, (N, 3) points) of every message on the topic, or of message ``index`` only."""
    count = sum(int(c.msgcount) for c in conns)
    if count == 0:
        raise _fail(path, f"topic '{topic}' holds no messages")
    wanted = None
    if index is not None:
        if not -count <= index < count:
            raise _fail(path, f"index {index} is out of range: topic '{topic}' holds {count} message(s)")
        wanted = int(index) % count
    out = []
    for k, (conn, _, raw) in enumerate(reader.messages(connections=conns)):
        if wanted is not None and k != wanted:
            continue
        msg = reader.deserialize(raw, conn.msgtype)
        out.append((str(msg.header.frame_id), _pointcloud2_xyz(path, msg, f"message {k} on '{topic}'")))
        if wanted is not None:
            return out
    if len(out) != count:
        raise _fail(path, f"topic '{topic}' should hold {count} messages by the bag's index, "
                          f"but {len(out)} could be read")
    return out


def _xyz_dtype(path: str, msg: Any, where: str) -> np.dtype:
    """A structured dtype viewing one point's x, y, z in the message's byte order."""
    fields: dict[str, Any] = {}
    for f in msg.fields:
        fields.setdefault(str(f.name), f)
    missing = [c for c in "xyz" if c not in fields]
    if missing:
        raise _fail(path, f"{where}: PointCloud2 has no field(s) {missing} (fields: {list(fields)})")
    order = ">" if msg.is_bigendian else "<"
    step = int(msg.point_step)
    formats, offsets, ends = [], [], []
    for c in "xyz":
        f = fields[c]
        code = _POINTFIELD_TYPES.get(int(f.datatype))
        if code is None:
            raise _fail(path, f"{where}: field '{c}' has datatype {int(f.datatype)}, "
                              f"not a PointField type (1 = INT8 ... 8 = FLOAT64)")
        size = np.dtype(code).itemsize
        if int(f.offset) + size > step:
            raise _fail(path, f"{where}: field '{c}' ({size} bytes at offset {int(f.offset)}) "
                              f"does not fit in point_step {step}")
        formats.append(order + code)
        offsets.append(int(f.offset))
        ends.append(int(f.offset) + size)
    return np.dtype({"names": ["x", "y", "z"], "formats": formats, "offsets": offsets, "itemsize": max(ends)})


def _pointcloud2_xyz(path: str, msg: Any, where: str) -> np.ndarray:
    """x, y, z of a PointCloud2 as (height * width, 3) float64, row by row, NaN points kept."""
    dtype = _xyz_dtype(path, msg, where)
    height, width = int(msg.height), int(msg.width)
    step, row = int(msg.point_step), int(msg.row_step)
    if height * width == 0:
        return np.empty((0, 3), dtype=np.float64)
    if height > 1 and row < width * step:
        raise _fail(path, f"{where}: row_step {row} is less than width {width} x point_step {step}")
    data = msg.data if isinstance(msg.data, np.ndarray) else np.frombuffer(msg.data, dtype=np.uint8)
    need = (height - 1) * row + width * step
    if data.nbytes < need:
        raise _fail(path, f"{where}: data holds {data.nbytes} bytes, {height} x {width} points "
                          f"(point_step {step}, row_step {row}) need {need}")
    points = np.ndarray((height, width), dtype=dtype, buffer=np.ascontiguousarray(data).view(np.uint8),
                        strides=(row if height > 1 else need, step))
    out = np.empty((height, width, 3), dtype=np.float64)
    with np.errstate(invalid="ignore"):  # a float32 signalling NaN becomes a quiet NaN, silently
        for j, c in enumerate("xyz"):
            out[:, :, j] = points[c]
    return out.reshape(-1, 3)


# --------------------------------------------------------------------------- LAS / LAZ
def _laspy(path: str) -> Any:
    """The ``laspy`` module, or a ValueError saying what to install."""
    try:
        import laspy
    except ImportError:
        raise _fail(path, "reading LAS/LAZ needs the 'laspy' package (LAZ also 'lazrs'): "
                          "pip install 'laspy[lazrs]'") from None
    return laspy


#: Points decompressed per LAZ block: memory follows the data, not a header's point count.
_LAZ_BLOCK = 1 << 20
_LAS_HEADER_MIN = 227  # [bytes] public header block of LAS 1.0-1.2
_LAS_VLR_HEADER = 54  # [bytes] header of one variable length record


def _load_las(path: str) -> np.ndarray:
    """x, y, z of a LAS/LAZ file: X * scale + offset in float64 [m], in the file's CRS."""
    laspy = _laspy(path)
    _check_las_header(path)
    xyz_only = laspy.DecompressionSelection.base().decompress_z()  # point formats 6-10: skip other layers
    # lazrs' sequential decompressor: on corrupt chunks its parallel one panicked where this one fails cleanly
    backend = laspy.LazBackend.Lazrs
    try:
        with _quiet_logger("laspy"), laspy.open(path, read_evlrs=False, decompression_selection=xyz_only,
                                                laz_backend=backend) as reader:
            header = reader.header
            if header.are_points_compressed:
                if not backend.is_available():
                    raise _fail(path, "reading LAZ needs the 'lazrs' package: pip install 'laspy[lazrs]'")
                blocks = [_las_xyz(header, pts) for pts in reader.chunk_iterator(_LAZ_BLOCK)]
            else:
                _check_las_size(path, header)
                blocks = [_las_xyz(header, reader.read_points(-1))]
    except _CloudFileError:
        raise
    except Exception as exc:  # laspy's header errors, lazrs' decompression errors
        raise _library_failure(path, "LAS/LAZ file", exc) from None
    except BaseException as exc:  # a Rust panic in lazrs is pyo3's PanicException, a BaseException
        if type(exc).__name__ != "PanicException":
            raise
        raise _library_failure(path, "LAS/LAZ file", exc) from None
    n = sum(len(b) for b in blocks)
    if n != header.point_count:
        raise _fail(path, f"holds {n} of the {header.point_count} points its header announces")
    if len(blocks) == 1:
        return blocks[0]
    return np.concatenate(blocks) if blocks else np.empty((0, 3), dtype=np.float64)


def _las_xyz(header: Any, points: Any) -> np.ndarray:
    """(n, 3) float64 [m] from the records' integer X, Y, Z, the header's scales and offsets."""
    out = np.empty((len(points), 3), dtype=np.float64)
    for j, c in enumerate("XYZ"):
        np.multiply(points.array[c], header.scales[j], out=out[:, j], dtype=np.float64)
        out[:, j] += header.offsets[j]
    return out


def _check_las_header(path: str) -> None:
    """The header fields laspy trusts to size its loops: the VLR count must fit
    between the header and the point data, which must start inside the file."""
    with open(path, "rb") as f:
        head = f.read(_LAS_HEADER_MIN)
    if head[:4] != b"LASF":
        raise _fail(path, "is not a LAS/LAZ file (no 'LASF' signature at byte 0)")
    if len(head) < _LAS_HEADER_MIN:
        raise _fail(path, f"is truncated: {len(head)} bytes, a LAS header needs {_LAS_HEADER_MIN}")
    header_size, data_offset, n_vlrs = struct.unpack_from("<HII", head, 94)
    size = os.path.getsize(path)
    if not _LAS_HEADER_MIN <= header_size <= data_offset <= size:
        raise _fail(path, f"header is corrupt: header size {header_size} and point data offset {data_offset} "
                          f"must satisfy {_LAS_HEADER_MIN} <= header size <= offset <= file size {size}")
    if n_vlrs * _LAS_VLR_HEADER > data_offset - header_size:
        raise _fail(path, f"header is corrupt: {n_vlrs} VLRs do not fit in the "
                          f"{data_offset - header_size} bytes between the header and the point data")
    point_format, point_size = struct.unpack_from("<BH", head, 104)
    if point_format & 0x80:  # the LASzip convention marks compressed point data in the format id
        _check_laz_chunk_table(path, data_offset, max(point_size, 1), size)


def _check_laz_chunk_table(path: str, data_offset: int, point_size: int, size: int) -> None:
    """lazrs reserves memory for the chunk table's chunk count before reading the chunks (and
    aborts the process if that fails); every chunk starts with one raw point record, so the
    count cannot exceed the compressed bytes over the point size."""
    with open(path, "rb") as f:
        f.seek(data_offset)
        raw = f.read(8)
        table = struct.unpack("<q", raw)[0] if len(raw) == 8 else -1
        if table <= data_offset and size >= 8:  # the writer could not seek back: the offset is at the end
            f.seek(size - 8)
            table = struct.unpack("<q", f.read(8))[0]
        if table <= data_offset:
            return  # no chunk table: lazrs reads the chunks in sequence
        if table + 8 > size:
            raise _fail(path, f"is truncated: the LAZ chunk table at byte {table} lies beyond the end "
                              f"of the file ({size} bytes)")
        f.seek(table + 4)
        chunks = struct.unpack("<I", f.read(4))[0]
    most = (table - data_offset - 8) // point_size
    if chunks > most:
        raise _fail(path, f"LAZ chunk table is corrupt: {chunks} chunks cannot fit in the "
                          f"{table - data_offset - 8} bytes of compressed points")


def _check_las_size(path: str, header: Any) -> None:
    """Refuse an uncompressed LAS whose point records run past the end of the file."""
    size = header.point_format.size
    need = header.offset_to_point_data + header.point_count * size
    have = os.path.getsize(path)
    if have < need:
        raise _fail(path, f"is truncated: {header.point_count} points of {size} bytes from byte "
                          f"{header.offset_to_point_data} need {need} bytes, the file has {have}")


def save_cloud(
    path: PathLike,
    points: np.ndarray,
    *,
    encoding: str = "binary_compressed",
    precision: str = "float64",
) -> None:
    """Write points, a numeric array of shape (N, 3) [m], by the extension.

    ``.pcd``: PCL's PCDWriter, ``encoding`` one of ascii, binary,
    binary_compressed.  ``.ply``: ``encoding`` ascii or binary (little endian).
    ``precision`` float64 (lossless, PCD ``F 8`` / PLY ``double``) or float32
    (the common PCL convention, ~7 significant digits: it loses millimetres
    at UTM-sized coordinates).  ``.npy``: float64.  ``.xyz``/``.txt``: space
    separated, ``.csv``: comma separated with an ``x,y,z`` header; both with
    17 significant digits, so they reload exactly.

    Raises ``ValueError`` for a bad array, option or extension, or a path
    that cannot be written.
    """
    p = _fspath(path)
    arr = np.asarray(points)
    if arr.dtype.kind not in "iuf" or arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"points must be a numeric array of shape (N, 3), got {arr.dtype} {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    ext = Path(p).suffix.lower()
    if ext not in SAVE_EXTENSIONS:
        raise _fail(p, f"unsupported extension '{ext}' for writing (supported: {', '.join(SAVE_EXTENSIONS)})")
    if precision not in _PRECISIONS:
        raise ValueError(f"precision must be one of {_PRECISIONS}, got {precision!r}")
    prec = getattr(_core.CloudPrecision, precision)
    if ext == ".pcd":
        if encoding not in _PCD_ENCODINGS:
            raise ValueError(f"PCD encoding must be one of {_PCD_ENCODINGS}, got {encoding!r}")
        _core.write_pcd(p, arr, getattr(_core.PcdEncoding, encoding), prec)
        return
    if ext == ".ply":
        ply_encoding = "binary" if encoding == "binary_compressed" else encoding
        if ply_encoding not in ("ascii", "binary"):
            raise ValueError(f"PLY encoding must be 'ascii' or 'binary', got {encoding!r}")
        _core.write_ply(p, arr, ply_encoding == "binary", prec)
        return
    parent = os.path.dirname(p) or "."
    if not os.path.isdir(parent):
        raise _fail(p, f"cannot be written: directory '{parent}' does not exist")
    if os.path.isdir(p):
        raise _fail(p, "is a directory, not a file")
    if ext == ".npy":
        np.save(p, arr, allow_pickle=False)
    elif ext == ".csv":
        np.savetxt(p, arr, fmt="%.17g", delimiter=",", header="x,y,z", comments="")
    else:  # the comment line keeps an empty cloud's file non-empty, so it loads back
        np.savetxt(p, arr, fmt="%.17g", delimiter=" ", header="x y z [m]", comments="# ")


# ----------------------------------------------------------------- chunked reading

#: Extensions iter_cloud_chunks streams.
CHUNK_EXTENSIONS = (".pcd", ".ply", ".npy", ".las", ".laz")
_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4", ("I", 8): "i8",
              ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8"}
_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def iter_cloud_chunks(path: PathLike, chunk_points: int = 1 << 20) -> Iterator[np.ndarray]:
    """The points of a cloud file as consecutive (n, 3) float64 blocks of at
    most ``chunk_points`` rows, never holding the whole cloud.

    Concatenated, the blocks equal :func:`load_cloud` of the file (NaN rows
    kept).  Formats: PCD ascii and binary (not binary_compressed, whose
    columns are compressed as one block: convert it with :func:`save_cloud`
    first), PLY ascii and binary (little or big endian, the vertex element
    first), ``.npy`` (memory-mapped) and LAS/LAZ (laspy's chunk iterator).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: an unsupported format or encoding, a malformed header, or
            an unreadable chunk; the message names the file and, for a chunk,
            the byte offset where it starts.
    """
    if isinstance(chunk_points, bool) or not isinstance(chunk_points, (int, np.integer)) or chunk_points < 1:
        raise ValueError(f"chunk_points must be an integer >= 1, got {chunk_points!r}")
    p = _fspath(path)
    ext = _check_input_file(p)
    if ext not in CHUNK_EXTENSIONS:
        raise _fail(p, f"cannot be read in chunks (extension '{ext}'; chunked formats: "
                       f"{', '.join(CHUNK_EXTENSIONS)}); load it with load_cloud or convert it")
    n = int(chunk_points)
    if ext == ".npy":
        yield from _npy_chunks(p, n)
    elif ext == ".pcd":
        yield from _pcd_chunks(p, n)
    elif ext == ".ply":
        yield from _ply_chunks(p, n)
    else:
        yield from _las_chunks(p, n)


def _npy_chunks(path: str, n: int) -> Iterator[np.ndarray]:
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except Exception as exc:
        raise _library_failure(path, ".npy file", exc) from None
    for i in range(0, max(len(arr), 1), n):
        block = arr[i:i + n]
        if len(block) == 0:
            return
        yield _as_float64(np.array(block))


def _read_header_lines(path: str, end: Any, limit: int = 1 << 16) -> tuple[list[str], int]:
    """The text lines of a header up to and including the one ``end(line)``
    accepts, and the byte offset just after it."""
    lines: list[str] = []
    offset = 0
    with open(path, "rb") as f:
        while offset < limit:
            raw = f.readline()
            if not raw:
                break
            offset += len(raw)
            line = raw.decode("ascii", errors="replace").strip()
            lines.append(line)
            if end(line):
                return lines, offset
    raise _fail(path, f"header has no end line within its first {offset} bytes")


def _pcd_chunks(path: str, n: int) -> Iterator[np.ndarray]:
    lines, offset = _read_header_lines(path, lambda s: s.upper().startswith("DATA"))
    head: dict[str, list[str]] = {}
    for line in lines:
        if line and not line.startswith("#"):
            key, *vals = line.split()
            head[key.upper()] = vals
    try:
        fields = head["FIELDS"]
        sizes = [int(s) for s in head["SIZE"]]
        types = head["TYPE"]
        counts = [int(c) for c in head.get("COUNT", ["1"] * len(fields))]
        npts = int(head["POINTS"][0])
        encoding = head["DATA"][0].lower()
    except (KeyError, IndexError, ValueError):
        raise _fail(path, "PCD header lacks or garbles FIELDS, SIZE, TYPE, COUNT, POINTS or DATA") from None
    if not all(f in fields for f in "xyz"):
        raise _fail(path, f"PCD has no x, y, z fields (fields: {' '.join(fields)})")
    if not len(fields) == len(sizes) == len(types) == len(counts):
        raise _fail(path, "PCD header's FIELDS, SIZE, TYPE and COUNT differ in length")
    if encoding == "binary_compressed":
        raise _fail(path, "binary_compressed PCD cannot be read in chunks (its columns are one compressed "
                          "block); convert it to binary PCD with save_cloud(..., encoding='binary')")
    if encoding == "ascii":
        cols = {}
        col = 0
        for f, c in zip(fields, counts):
            cols[f] = col
            col += c
        yield from _ascii_chunks(path, offset, npts, n, [cols["x"], cols["y"], cols["z"]])
        return
    if encoding != "binary":
        raise _fail(path, f"unknown PCD DATA encoding '{encoding}'")
    dtype_fields: list[Any] = []
    for i, (f, s, t, c) in enumerate(zip(fields, sizes, types, counts)):
        code = _PCD_TYPES.get((t.upper(), s))
        if code is None:
            raise _fail(path, f"PCD field '{f}' has an unsupported TYPE {t} SIZE {s}")
        name = f if f in "xyz" and f not in [d[0] for d in dtype_fields] else f"_f{i}"
        dtype_fields.append((name, "<" + code, (c,)) if c > 1 else (name, "<" + code))
    yield from _binary_chunks(path, offset, npts, n, np.dtype(dtype_fields))


def _ply_chunks(path: str, n: int) -> Iterator[np.ndarray]:
    lines, offset = _read_header_lines(path, lambda s: s == "end_header")
    if not lines or lines[0] != "ply":
        raise _fail(path, "is not a PLY file (no 'ply' on its first line)")
    fmt = ""
    npts = -1
    props: list[tuple[str, str]] = []
    element = ""
    for line in lines[1:]:
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "format" and len(tok) >= 2:
            fmt = tok[1]
        elif tok[0] == "element" and len(tok) >= 3:
            if element == "" and tok[1] != "vertex":
                raise _fail(path, f"PLY's first element is '{tok[1]}', chunked reading needs 'vertex' first")
            element = tok[1]
            if element == "vertex":
                npts = int(tok[2]) if tok[2].isdigit() else -1
        elif tok[0] == "property" and element == "vertex":
            if len(tok) != 3 or tok[1] not in _PLY_TYPES:
                raise _fail(path, f"PLY vertex property '{line}' is not a scalar of a known type")
            props.append((tok[2], _PLY_TYPES[tok[1]]))
    names = [p for p, _ in props]
    if npts < 0 or not all(c in names for c in "xyz"):
        raise _fail(path, "PLY header has no vertex element with x, y, z properties")
    if fmt == "ascii":
        yield from _ascii_chunks(path, offset, npts, n, [names.index(c) for c in "xyz"])
        return
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
    if order is None:
        raise _fail(path, f"unknown PLY format '{fmt}'")
    dtype = np.dtype([(name if name in "xyz" else f"_p{i}", order + code) for i, (name, code) in enumerate(props)])
    yield from _binary_chunks(path, offset, npts, n, dtype)


def _binary_chunks(path: str, offset: int, npts: int, n: int, dtype: np.dtype) -> Iterator[np.ndarray]:
    """Records of `dtype` from byte `offset`, `n` at a time (memory-mapped)."""
    size = os.path.getsize(path)
    need = offset + npts * dtype.itemsize
    if size < need:
        first_bad = offset + ((size - offset) // dtype.itemsize) * dtype.itemsize
        raise _fail(path, f"is truncated: {npts} points of {dtype.itemsize} bytes from byte {offset} need "
                          f"{need} bytes, the file has {size}; the chunk at byte offset {first_bad} is unreadable")
    with open(path, "rb") as f:  # plain reads: a memory map would keep the whole file resident
        f.seek(offset)
        for i in range(0, npts, n):
            rec = np.fromfile(f, dtype=dtype, count=min(n, npts - i))
            if len(rec) != min(n, npts - i):
                raise _fail(path, f"unreadable chunk at byte offset {offset + i * dtype.itemsize}")
            out = np.empty((len(rec), 3), dtype=np.float64)
            for j, c in enumerate("xyz"):
                out[:, j] = rec[c]
            yield out


def _ascii_chunks(path: str, offset: int, npts: int, n: int, cols: list[int]) -> Iterator[np.ndarray]:
    """Whitespace-separated rows from byte `offset`, columns `cols`, `n` at a time."""
    done = 0
    with open(path, "rb") as f:
        f.seek(offset)
        pos = offset
        while done < npts:
            want = min(n, npts - done)
            start = pos
            raw_lines: list[bytes] = []
            while len(raw_lines) < want:
                raw = f.readline()
                if not raw:
                    break
                pos += len(raw)
                if raw.strip():
                    raw_lines.append(raw)
            if len(raw_lines) < want:
                raise _fail(path, f"holds {done + len(raw_lines)} of the {npts} points its header announces; "
                                  f"the chunk at byte offset {start} is short")
            try:
                table = np.loadtxt(raw_lines, dtype=np.float64, ndmin=2, usecols=cols)
            except ValueError as exc:
                raise _fail(path, f"unreadable chunk at byte offset {start}: {exc}") from None
            done += len(table)
            yield np.ascontiguousarray(table)


def _las_chunks(path: str, n: int) -> Iterator[np.ndarray]:
    laspy = _laspy(path)
    _check_las_header(path)
    xyz_only = laspy.DecompressionSelection.base().decompress_z()
    backend = laspy.LazBackend.Lazrs
    done = 0
    try:
        with _quiet_logger("laspy"), laspy.open(path, read_evlrs=False, decompression_selection=xyz_only,
                                                laz_backend=backend) as reader:
            header = reader.header
            if header.are_points_compressed and not backend.is_available():
                raise _fail(path, "reading LAZ needs the 'lazrs' package: pip install 'laspy[lazrs]'")
            if not header.are_points_compressed:
                _check_las_size(path, header)
            for pts in reader.chunk_iterator(n):
                block = _las_xyz(header, pts)
                done += len(block)
                yield block
    except _CloudFileError:
        raise
    except Exception as exc:
        where = ""
        with contextlib.suppress(Exception):
            where = f" (the chunk after point {done}, from byte offset ~{header.offset_to_point_data + done * header.point_format.size})"
        raise _library_failure(path, "LAS/LAZ file" + where, exc) from None
    if done != header.point_count:
        raise _fail(path, f"holds {done} of the {header.point_count} points its header announces")
