"""
Recordings of the node suite: read a rosbag2/MCAP bag into arrays.

docs/analysis.md, "How a bag becomes arrays", says how: the readers (``rosbags``, the
``mcap`` reader for publish times, a sequential salvage for a killed recorder), the step
grid k, the names of ``core.simulation.SimResult`` (a bag and an in-process run feed the
same metrics) and ``tau_i``'s one-step shift (``bag.writer.write_bag`` shifts it back).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import functools
import io
from pathlib import Path
import struct

import numpy as np
import yaml

from . import cdr, clock_time, grid

# the topic contract lives in rfnn_control.interfaces
from ..interfaces import (CLOCK, COMMANDS, DEFAULT_DT, DIAGNOSTICS, JOINT_NAMES,  # noqa: E402,F401
                          JOINT_STATES, OPTIONAL_TOPICS, PARAMETER_EVENTS, SIGNAL_NAMES, SIGNALS,
                          stamp_ns as _stamp_ns, TOPICS, TRUE_SIGNAL_NAMES, TRUE_SIGNALS)
from ..interfaces import POINT as REF_POINT, TRAJECTORY as REF_TRAJECTORY  # noqa: E402

# What each topic gives the analysis (for "missing topic" messages).
PROVIDES = {
    CLOCK: 'the sim clock (message count only)',
    JOINT_STATES: ('q, q̇, applied torque τ: tracking error, applied effort, Cartesian path, '
                   'timing'),
    COMMANDS: 'commanded torque τd: commanded effort',
    REF_TRAJECTORY: "q_d, q̇_d, q̈_d: tracking error from the plant's state",
    REF_POINT: 'the Cartesian reference (x_d, y_d)',
    SIGNALS: "the controller's internal signals: estimates σ̂0 σ̂3 σ̂4 â ẑ T̂f d̂±, u, u_r",
    DIAGNOSTICS: 'the plant-measured command latency, mode and watchdog',
    TRUE_SIGNALS: 'the true z, T_f and T_L the estimates are judged against',
}


# where a recording keeps the run's metadata: docs/analysis.md, "Run metadata the analysis uses"
METADATA_RECORD = 'rfnn_control'
METADATA_PREFIX = 'rfnn_control.'


class BagError(Exception):
    """Nothing could be read from the path; the message says why."""


@functools.lru_cache(maxsize=1)
def typestore():
    """Return the ROS 2 Jazzy typestore of rosbags (message classes, CDR codec)."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def stamp_ns(stamp) -> int:
    """Return a decoded stamp as integer nanoseconds (numpy fields made ints)."""
    return _stamp_ns(stamp) if isinstance(stamp.sec, int) else (
        int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec))


# -- raw access ---------------------------------------------------------------
@dataclass
class RawBag:
    """
    Every message of a bag as (topic, msgtype, log time ns, CDR bytes), in log-time order.

    :func:`open_raw` says what ``lazy`` and ``publish`` change; a publish time is the
    publisher's DDS source timestamp (wall clock), the log time where the storage has none.
    """

    path: Path
    status: str                      # "complete" | "truncated" | "empty"
    reader: str                      # which library read it
    messages: list                   # [(topic, msgtype, log_time_ns, bytes)]; lazy: an iterator
    topic_types: dict                # topic -> msgtype (every topic the bag declares)
    custom: dict = field(default_factory=dict)     # rfnn_control metadata found
    notes: list = field(default_factory=list)
    expected: int | None = None      # messages the bag's summary announces, if it has one


def _mcap_files(path: Path) -> list:
    return sorted(p for p in path.iterdir() if p.suffix == '.mcap')


def open_raw(path, lazy: bool = False, publish: bool = False) -> RawBag:
    """
    Read every message of a rosbag2 directory or a bare .mcap.

    A truncated MCAP (recorder killed) is read sequentially instead.

    Parameters
    ----------
    path : str or pathlib.Path
        The bag directory or file.
    lazy : bool
        Leave ``messages`` an iterator that reads them from the files as it
        is iterated (in the files' order; the other fields are final once it
        is read through) instead of a list in log-time order.
    publish : bool
        Give each message's publish time too (a 5-tuple): a complete MCAP is
        then read with the mcap library (rosbags does not give it).

    Returns
    -------
    RawBag
        Every message, the topics' types, the rfnn_control metadata found.

    Raises
    ------
    BagError
        If nothing is readable; the message says why.

    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or directory')
    notes = []
    if path.is_dir():
        files = _mcap_files(path)
        has_meta = (path / 'metadata.yaml').is_file()
        if has_meta:
            try:
                return _read_rosbags(path, lazy, publish)
            except Exception as exc:   # noqa: BLE001 - any reader failure: try salvaging
                notes.append(f'rosbags could not open the bag ({exc})')
        else:
            notes.append('no metadata.yaml (the recorder did not close the bag: killed?)')
        if not files:
            others = sorted(p.name for p in path.iterdir())
            raise BagError(f'{path}: no .mcap file in the directory'
                           + (f" (it holds {', '.join(others[:10])})" if others
                              else ' (it is empty)')
                           + ('; ' + '; '.join(notes) if notes else ''))
        if not has_meta:
            # an MCAP that was closed properly (recorder killed after closing it)
            # is still complete: try the library first
            try:
                if len(files) == 1:
                    raw = _read_rosbags(files[0], lazy, publish)
                    raw.notes[:0] = notes
                    return raw
            except Exception as exc:   # noqa: BLE001
                notes.append(f'rosbags could not open {files[0].name} ({exc})')
        overlay = {}
        if has_meta:   # metadata.yaml was readable even if its storage was not
            try:
                info = yaml.safe_load((path / 'metadata.yaml').read_text()) or {}
                overlay = _metadata_from_record('rosbag2',
                                                {'serialized_metadata': yaml.safe_dump(info)})
            except Exception:   # noqa: BLE001
                pass
        parts = [_read_sequential(f, publish) for f in files]
        return _settled(_merge(parts, path, notes, overlay), lazy)
    if path.stat().st_size == 0:
        raise BagError(f'{path}: the file is empty (0 bytes)')
    if path.suffix not in ('.mcap', '.db3'):
        raise BagError(f'{path}: not a rosbag2 directory or an .mcap/.db3 file')
    try:
        return _read_rosbags(path, lazy, publish)
    except Exception as exc:   # noqa: BLE001
        if path.suffix != '.mcap':
            raise BagError(f'{path}: cannot read: {exc}') from exc
        notes.append(f'rosbags could not open the file ({exc})')
    return _settled(_merge([_read_sequential(path, publish)], path, notes), lazy)


def _settled(raw: RawBag, lazy: bool) -> RawBag:
    """Return a sequentially read bag as is (lazy), or read into memory in log-time order."""
    if not lazy:
        raw.messages = sorted(raw.messages, key=lambda m: m[2])   # settles raw's fields too
    return raw


def _merge(parts: list, path: Path, notes: list, overlay: dict | None = None) -> RawBag:
    """
    Return the parts (segments read sequentially) as one bag, read as it is iterated.

    Its status, types, metadata (``overlay`` from metadata.yaml under what the
    files hold) and notes are settled when the messages have been read through.
    """
    raw = RawBag(path, 'complete', parts[0].reader if parts else 'mcap', [], {}, {}, notes)

    def messages():
        n = 0
        for p in parts:
            for m in p.messages:
                n += 1
                yield m
            raw.topic_types.update(p.topic_types)
            raw.custom.update(p.custom)
            raw.notes.extend(p.notes)
            if p.status == 'truncated':
                raw.status = 'truncated'
        raw.custom = {**(overlay or {}), **raw.custom}
        if not n and raw.status == 'complete':
            raw.status = 'empty'
    raw.messages = messages()
    return raw


def _read_rosbags(path: Path, lazy: bool = False, publish: bool = False) -> RawBag:
    from rosbags.rosbag2 import Reader
    mcaps = [path] if path.suffix == '.mcap' else (_mcap_files(path) if path.is_dir() else [])
    mcap = publish and bool(mcaps)
    with Reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        expected = int(reader.message_count)
        if lazy:
            msgs = None
        elif mcap:
            msgs = sorted(_mcap_messages(mcaps), key=lambda m: m[2])
        else:
            msgs = [(c.topic, c.msgtype, t, bytes(d)) + ((t,) if publish else ())
                    for c, t, d in reader.messages()]
        custom = {}
        meta = getattr(reader.storage, 'metadata', None)
        for k, v in ((getattr(meta, 'custom', None) or {}).items()):
            if str(k).startswith(METADATA_PREFIX):
                custom[k[len(METADATA_PREFIX):]] = v
    for f in mcaps:   # metadata records inside the MCAP (indexed: cheap)
        try:
            custom = {**_mcap_metadata(f), **custom}
        except Exception:   # noqa: BLE001 - metadata is optional
            pass
    how = (f"mcap {_version('mcap')} reader (rosbags {_version('rosbags')} for the metadata)"
           if mcap else f"rosbags {_version('rosbags')} rosbag2.Reader")
    raw = RawBag(path, 'complete' if lazy or msgs else 'empty', how, msgs, types, custom,
                 expected=expected)
    if lazy:
        raw.messages = _rosbags_messages(path, raw, publish, mcap)
    return raw


class StreamFailed(Exception):
    """rosbags opened a bag (``open_raw(lazy=True)``) but failed while reading its messages."""


def _rosbags_messages(path: Path, raw: RawBag, publish: bool = False, mcap: bool = False):
    """Yield the messages of a bag rosbags opened, from its files; settle ``raw.status``."""
    from rosbags.rosbag2 import Reader
    n = 0
    try:
        if mcap:
            for m in _mcap_messages([path] if path.suffix == '.mcap' else _mcap_files(path)):
                n += 1
                yield m
        else:
            with Reader(path) as reader:
                for c, t, d in reader.messages():
                    n += 1
                    yield (c.topic, c.msgtype, t, bytes(d)) + ((t,) if publish else ())
    except Exception as exc:   # noqa: BLE001 - any reader failure: read it eagerly
        raise StreamFailed(str(exc)) from exc
    raw.status = 'complete' if n else 'empty'


def _mcap_messages(files):
    """Yield (topic, msgtype, log, data, publish) of complete MCAP files, in the files' order."""
    from mcap.reader import NonSeekingReader
    for path in files:
        with open(path, 'rb') as f:     # streamed front to back: a chunk in memory at a time
            for schema, channel, m in NonSeekingReader(f).iter_messages(log_time_order=False):
                yield (channel.topic, schema.name if schema else '?', m.log_time, bytes(m.data),
                       m.publish_time)


def _version(dist):
    from importlib.metadata import version
    try:
        return version(dist)
    except Exception:   # noqa: BLE001
        return '?'


def _mcap_metadata(path: Path) -> dict:
    from mcap.reader import make_reader
    out = {}
    with open(path, 'rb') as f:
        for m in make_reader(f).iter_metadata():
            out.update(_metadata_from_record(m.name, m.metadata))
    return out


def _metadata_from_record(name: str, meta: dict) -> dict:
    if name == METADATA_RECORD:
        return dict(meta)
    if name == 'rosbag2' and 'serialized_metadata' in meta:
        try:
            info = yaml.safe_load(meta['serialized_metadata']) or {}
            info = info.get('rosbag2_bagfile_information', info)
            custom = info.get('custom_data') or {}
            return {k[len(METADATA_PREFIX):]: v for k, v in custom.items()
                    if str(k).startswith(METADATA_PREFIX)}
        except Exception:   # noqa: BLE001
            return {}
    return {}


def _decompress(data: bytes, compression: str) -> bytes:
    """Return a chunk's records; of a cut-off chunk, as much as the stream decoders yield."""
    if compression == '':
        return bytes(data)
    if compression == 'zstd':
        try:
            import zstandard
            return zstandard.ZstdDecompressor().decompressobj().decompress(bytes(data))
        except ImportError:
            from backports import zstd
            return zstd.ZstdDecompressor().decompress(bytes(data))
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.LZ4FrameDecompressor().decompress(bytes(data))
    raise ValueError(f'unsupported chunk compression {compression!r}')


_MAGIC = b'\x89MCAP0\r\n'
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL = 0x02, 0x03, 0x04
_OP_MESSAGE, _OP_CHUNK, _OP_METADATA = 0x05, 0x06, 0x0C


def _walk(buf, pos: int, in_chunk: bool = False):
    """
    Yield MCAP records from ``buf[pos:]``, parsed with the mcap library's record classes.

    Returns (end position, footer seen, incomplete tail bytes, chunks salvaged
    partially, chunks lost). An incomplete record at the end (a file cut while
    being written) stops the walk; if it is a chunk, the string 'cut' is
    yielded where it starts and its complete inner records are still yielded
    (uncompressed, or as far as the compressed stream decodes).
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Chunk, Message, Metadata, Schema

    readers = {_OP_SCHEMA: Schema.read, _OP_CHANNEL: Channel.read, _OP_METADATA: Metadata.read}
    n = len(buf)
    partial = lost = 0
    while pos + 9 <= n:
        op = buf[pos]
        (length,) = struct.unpack_from('<Q', buf, pos + 1)
        body_start, body_end = pos + 9, pos + 9 + length
        if body_end > n:                       # cut off inside this record
            if op == _OP_CHUNK and not in_chunk:
                yield 'cut'                    # where the cut-off chunk starts
                got = yield from _salvage_chunk(buf[body_start:n])
                partial = 1 if got > 0 else -1   # -1: cut-off chunk with nothing decodable
            return pos, False, n - pos, partial, lost
        body = buf[body_start:body_end]
        if op == _OP_FOOTER and not in_chunk:
            return body_end, True, 0, partial, lost
        if op == _OP_MESSAGE:
            yield Message.read(ReadDataStream(io.BytesIO(body)), length)
        elif op in readers:
            yield readers[op](ReadDataStream(io.BytesIO(body)))
        elif op == _OP_CHUNK and not in_chunk:
            try:
                ch = Chunk.read(ReadDataStream(io.BytesIO(body)))
                inner = _decompress(ch.data, ch.compression)
                yield from _walk(inner, 0, in_chunk=True)
            except Exception:   # noqa: BLE001 - a damaged chunk: skip it, count it
                lost += 1
        pos = body_end
    return pos, False, n - pos, partial, lost


def _salvage_chunk(body):
    """Yield the complete records of a chunk whose end is missing; return the bytes decoded."""
    if len(body) < 28 + 4:
        return 0
    (clen,) = struct.unpack_from('<I', body, 28)
    head = 32 + clen + 8
    if len(body) < head:
        return 0
    compression = bytes(body[32:32 + clen]).decode(errors='replace')
    try:
        inner = _decompress(body[head:], compression)
    except Exception:   # noqa: BLE001
        return 0
    yield from _walk(inner, 0, in_chunk=True)
    return len(inner)


def _read_sequential(path: Path, publish: bool = False) -> RawBag:
    """Walk an MCAP front to back (no summary needed), as its messages are iterated."""
    size = path.stat().st_size
    if size == 0:
        return RawBag(path, 'empty', 'mcap', [], {}, {}, [f'{path.name} is empty (0 bytes)'])
    raw = RawBag(path, 'truncated', 'mcap records read sequentially + rosbags typestore',
                 [], {}, {}, [])
    raw.messages = _sequential_messages(path, size, raw, publish)
    return raw


def _sequential_messages(path: Path, size: int, raw: RawBag, publish: bool = False):
    """
    Yield every complete message record of an MCAP, in file order.

    When read through, ``raw`` holds the status, the topics' types, the
    metadata found and the notes on what was cut off or lost.
    """
    import mmap

    from mcap.records import Channel, Message, Metadata, Schema

    schemas, channels, notes = {}, {}, []
    count, kept, cut_at = 0, 0, []          # count: every message record, kept: on a channel
    with open(path, 'rb') as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        if buf[:len(_MAGIC)] != _MAGIC:
            raise BagError(f'{path}: not an MCAP file (no MCAP magic at the start)')
        walk = _walk(buf, len(_MAGIC))
        try:
            while True:
                try:
                    rec = next(walk)
                except StopIteration as stop:
                    pos, footer, tail, partial, lost = stop.value
                    break
                if isinstance(rec, str):
                    cut_at.append(count)
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    count += 1
                    ch = channels.get(rec.channel_id)
                    if ch is not None:
                        kept += 1
                        sch = schemas.get(ch.schema_id)
                        yield ((ch.topic, sch.name if sch else '?', rec.log_time, bytes(rec.data))
                               + ((rec.publish_time,) if publish else ()))
                elif isinstance(rec, Metadata):
                    raw.custom.update(_metadata_from_record(rec.name, rec.metadata))
        except Exception as exc:   # noqa: BLE001 - damaged beyond the record framing
            if not count:
                raise BagError(f'{path}: not a readable MCAP file ({exc})') from exc
            footer, tail, partial, lost = False, 0, 0, 0
            notes.append(f'{path.name}: stopped at a damaged record ({exc})')
    raw.status = 'complete' if footer else 'truncated'
    if not footer:
        if partial > 0:
            what = (f'the chunk being written when the file ended (its last {tail} bytes are '
                    f'in the file) was cut off: its {count - cut_at[0]} complete messages '
                    'were kept, the rest of it is lost')
        elif partial < 0:
            what = (f'the chunk being written when the file ended was cut off after {tail} '
                    'bytes and nothing in it could be decoded (a compressed block is only '
                    'readable whole): its messages are lost')
        elif tail:
            what = f'the last {tail} bytes (a record cut off while being written) are lost'
        else:
            what = 'the file ends after a complete record (nothing cut in the middle)'
        notes.append(f'{path.name}: truncated (no summary, no footer; {size} bytes): read '
                     f'sequentially, {count} messages recovered; {what}')
    if lost:
        notes.append(f'{path.name}: {lost} chunk(s) could not be decoded and were skipped')
    for ch in channels.values():
        sch = schemas.get(ch.schema_id)
        raw.topic_types[ch.topic] = sch.name if sch else '?'
    if count > kept:
        notes.append(f'{path.name}: {count - kept} messages on channels never declared: skipped')
    if not kept and raw.status == 'complete':
        raw.status = 'empty'
    raw.notes = notes


# -- decoded recording ---------------------------------------------------------
@dataclass
class Recording:
    """A bag as arrays on the step grid, with what was found and what was not."""

    path: str
    status: str                     # complete | truncated | empty
    reader: str
    notes: list
    topic_types: dict               # every topic in the bag -> type
    counts: dict                    # messages read per topic (every topic)
    missing: dict                   # contract topic -> what is lost without it
    metadata: dict                  # case, controller, mode, config (dict), case_definition (dict)
    dt: float
    k: np.ndarray                   # step indices of the grid (int64)
    data: dict                      # SimResult naming -> array on the grid; plus "t"
    timing: dict                    # per-topic stamps and log times (ns, int64 arrays)
    diagnostics: list               # [(log_time_ns, {status name: {key: value}})]
    parameters: dict                # {node: {param: value}} from /parameter_events
    remap: dict = field(default_factory=dict)   # contract topic -> topic read in the bag
    gaps: list = field(default_factory=list)    # [(topic, kind, t1, t2, text)]: see grid.find_gaps
    # /diagnostics: [(log_time_ns, wall_ns, {status name: {key: value}})] (the controller's)
    ros_diagnostics: list = field(default_factory=list)
    # time_base clock: how the time axis was made (clock_time.ClockTime.describe), else None
    clock: dict | None = None

    @property
    def t(self):
        return self.data['t']

    def has(self, *names) -> bool:
        return all(n in self.data and np.isfinite(self.data[n]).any() for n in names)


def _remap_topics(remap: dict | None):
    """Return {contract topic: topic in the bag} (``remap`` = {contract name: bag name})."""
    remap = dict(remap or {})
    return {t: remap.get(t, t) for t in list(TOPICS) + list(OPTIONAL_TOPICS)}


def _fast_agrees(items, mtype: str, ts, n: int = 5) -> bool:
    """
    Return whether the fast decoder reads a topic's first messages as rosbags does.

    rosbags (the maintained reader) stays the authority on what a message
    says: the fast decoder is used for a topic only if it reads the topic's
    first ``n`` decodable messages exactly as rosbags does.
    """
    checked = 0
    for _, data, _ in items[:50]:
        try:
            ref = ts.deserialize_cdr(data, mtype)
        except Exception:   # noqa: BLE001 - a damaged message; counted later
            continue
        try:
            if not cdr.agrees(cdr.decode(data, mtype), ref, mtype):
                return False
        except ValueError:
            return False
        checked += 1
        if checked >= n:
            break
    return True


def read_bag(path, remap: dict | None = None, progress=None) -> Recording:
    """
    Read a recording of the suite into arrays on the step grid.

    Parameters
    ----------
    path : str or pathlib.Path
        A rosbag2 directory or a bare .mcap (.db3) file.
    remap : dict, optional
        {contract topic: topic in the bag} for topics recorded under other names.
    progress : callable, optional
        Called as ``progress(messages read, messages expected or None)`` every
        PROGRESS_EVERY messages and once at the end.

    Returns
    -------
    Recording
        The signals named as in SimResult, the timing, the diagnostics, the
        recorded metadata and parameters, and what is missing or damaged.

    Raises
    ------
    BagError
        When nothing is readable; the message names the path and why.

    """
    raw = open_raw(path, lazy=True, publish=True)
    try:
        return _read(raw, path, remap, progress)
    except StreamFailed:
        # the library failed partway: read it as the eager path does (salvaging)
        return _read(open_raw(path, publish=True), path, remap, progress)


PROGRESS_EVERY = 20000     # messages between two progress calls of read_bag


class _Decoding:
    """One contract topic's messages: decoded by the fast decoder or rosbags, into Columns."""

    CHECKED = 50       # the first messages _fast_agrees looks at

    def __init__(self, key, mtype, ts, cols):
        self.key, self.mtype, self.ts, self.cols = key, mtype, ts, cols
        self.pending = []          # the first messages, until the decoder is chosen
        self.fast = None
        self.bad = 0
        self.disagreed = False

    def add(self, logt, data, wall):
        if self.fast is None:
            self.pending.append((logt, data, wall))
            if len(self.pending) >= self.CHECKED:
                self.finish()
        else:
            self._decode(logt, data, wall)

    def finish(self):
        """Choose the decoder (if not yet chosen) and decode what waited for it."""
        if self.fast is None:
            known = self.mtype in cdr.DECODERS
            self.fast = known and _fast_agrees(self.pending, self.mtype, self.ts)
            self.disagreed = known and not self.fast
            for logt, data, wall in self.pending:
                self._decode(logt, data, wall)
            self.pending = []

    def _decode(self, logt, data, wall):
        try:
            msg = None
            if self.fast:
                try:
                    msg = cdr.decode(data, self.mtype)
                except ValueError:
                    pass        # not exactly the layout: rosbags decides
            if msg is None:
                msg = self.ts.deserialize_cdr(data, self.mtype)
        except Exception:   # noqa: BLE001 - a damaged message: count it
            self.bad += 1
            return
        self.cols.add(self.key, logt, msg, wall)


def _read(raw: RawBag, path, remap, progress=None) -> Recording:
    """Stream ``raw``'s messages into columns, then put them on the grid."""
    ts = typestore()
    names = _remap_topics(remap)
    back = {v: k for k, v in names.items()}
    counts, wrong_type, topics = {}, set(), {}
    cols = grid.Columns()
    read = 0
    for topic, msgtype, logt, data, wall in raw.messages:
        read += 1
        if progress is not None and read % PROGRESS_EVERY == 0:
            progress(read, raw.expected)
        counts[topic] = counts.get(topic, 0) + 1
        key = back.get(topic)
        if key is None:
            continue
        expected = TOPICS.get(key) or OPTIONAL_TOPICS.get(key)
        if msgtype != expected:
            wrong_type.add((topic, msgtype, expected))
            continue
        if key not in topics:
            topics[key] = _Decoding(key, expected, ts, cols)
        topics[key].add(logt, data, wall)
    notes = list(raw.notes)
    if progress is not None:
        progress(read, read)
    for topic, msgtype, expected in sorted(wrong_type):
        notes.append(f'{topic} has type {msgtype}, the contract says {expected}: ignored')
    for key, dec in topics.items():
        dec.finish()
        if dec.disagreed:
            notes.append(f'{names[key]}: the fast decoder disagreed with rosbags on the first '
                         'messages; decoded with rosbags')
        if dec.bad:
            notes.append(f'{names[key]}: {dec.bad} message(s) could not be decoded')

    missing = {t: PROVIDES[t] for t in TOPICS if not cols.has(t)}
    meta = _parse_metadata(raw.custom, notes)
    parameters = _parse_parameter_events(sorted(cols.parameter_events, key=lambda e: e[0]))
    dt = _dt_from(meta, parameters)
    joints = clock_time.recorded(meta, parameters, 'controller_node', 'joints') or JOINT_NAMES
    _order_commands(cols, meta, parameters, notes)
    clock = clock_time.build(cols, meta, parameters, dt, notes)
    step = dt if clock is None else clock.step_ns * 1e-9
    data, k, timing, diags = grid.assemble(cols, step, notes, joints, by_order=clock is not None)
    if clock is not None:
        clock.fill_reference(data, k, cols.trajectory, cols.point, notes)
    gaps = grid.find_gaps(cols, step, names)
    notes.extend(g[4] for g in gaps)
    return Recording(str(path), raw.status, raw.reader, notes, dict(raw.topic_types), counts,
                     missing, meta, step, k, data, timing, diags, parameters,
                     {a: b for a, b in names.items() if a != b}, gaps,
                     sorted(cols.ros_diagnostics, key=lambda d: d[1]),
                     None if clock is None else clock.describe(data, timing))


def _order_commands(cols, meta, parameters, notes) -> None:
    """Put the commands' two values in ``joints`` order (they come in ``command_joints``')."""
    order = clock_time.command_order(meta, parameters, notes)
    if order is not None:
        joints, cmd = order
        c = cols.commands
        if cmd.index(joints[0]) == 1:
            c['c1'], c['c2'] = c['c2'], c['c1']


def _parse_metadata(custom: dict, notes: list) -> dict:
    meta = {}
    for key, value in custom.items():
        if key in ('config', 'case_definition'):
            try:
                meta[key] = yaml.safe_load(value) if isinstance(value, str) else value
            except yaml.YAMLError as exc:
                notes.append(f'recorded {key} is not valid YAML ({exc}): ignored')
        elif key == 'duration':
            try:
                meta[key] = float(value)
            except (TypeError, ValueError):
                pass
        else:
            meta[key] = value
    return meta


_PARAM_FIELDS = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
                 5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
                 8: 'double_array_value', 9: 'string_array_value'}


def _parse_parameter_events(items) -> dict:
    params = {}
    for _, ev in items:
        node = str(ev.node).strip('/').split('/')[-1]
        for p in list(ev.new_parameters) + list(ev.changed_parameters):
            f = _PARAM_FIELDS.get(int(p.value.type))
            if f is None:
                continue
            v = getattr(p.value, f)
            if isinstance(v, np.ndarray):
                v = v.tolist()
            elif isinstance(v, (list, tuple)):
                v = list(v)
            params.setdefault(node, {})[p.name] = v
    return params


def _dt_from(meta: dict, parameters: dict) -> float:
    for src in ((meta.get('config') or {}).get('plant_node') or {},
                parameters.get('plant_node') or {}):
        try:
            dt = float(src['dt'])
            if dt > 0:
                return dt
        except (KeyError, TypeError, ValueError):
            pass
    return DEFAULT_DT


__all__ = ['BagError', 'Recording', 'RawBag', 'TOPICS', 'open_raw', 'read_bag', 'typestore']
