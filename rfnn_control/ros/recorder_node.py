"""
recorder_node: every topic of the graph into a rosbag2-style directory.

``DIR/metadata.yaml`` (rosbag2 format 9, storage ``mcap``) and
``DIR/<name>_0.mcap`` with ``ros2msg`` schemas and ``cdr`` messages. Messages
are taken serialized (``raw=True``) and written as they came off the wire,
never deserialised. Topics are discovered by polling the graph, so topics
that appear later are recorded from then on. The file is chunked and flushed
as it grows (a SIGKILL leaves a readable prefix, which rfnn_control.bag.reader
reads sequentially); SIGINT/SIGTERM finalise it.
"""
from __future__ import annotations

from datetime import datetime
import importlib
from pathlib import Path
import re
import sys
import time

from mcap.writer import CompressionType, Writer
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
import yaml

from .executor import NodeLoop
from .runtime import run_node, StartupError
from ..bag import writer as bag

DEPTH = 1000


def add_arguments(parser):
    parser.add_argument('-o', '--output', default=None,
                        help='recording directory (default rosbag2_YYYY_MM_DD-HH_MM_SS); '
                             'must not exist')
    parser.add_argument('--exclude', default=None,
                        help='regular expression of topics not to record')
    parser.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd',
                        help='mcap chunk compression (default zstd)')
    parser.add_argument('--chunk-size', type=int, default=512 * 1024,
                        help='bytes per mcap chunk (default 512 KiB)')
    parser.add_argument('--metadata-file', default=None,
                        help='YAML mapping of run metadata (strings) stored as custom_data '
                             "'rfnn_control.<key>' and as the MCAP metadata record 'rfnn_control'")
    parser.add_argument('--batch', type=float, default=0.004,
                        help='seconds to let messages queue between takes (default 0.004)')
    parser.add_argument('--discovery-period', type=float, default=0.1,
                        help='seconds between graph polls for new topics (default 0.1)')


# the recorder's options (it has no ROS parameters): name -> (lowest, highest, open below)
OPTION_RANGES = {'chunk_size': (1024, 1 << 30, False), 'batch': (0.0, 1.0, False),
                 'discovery_period': (0.0, 60.0, True)}


def _check_options(opts):
    """
    Check the options' ranges, as the other nodes' parameters are checked.

    A bad value stops the start-up with the option, the value and the range.
    """
    for name, (lo, hi, open_lo) in OPTION_RANGES.items():
        v = getattr(opts, name, None)
        if v is None:
            continue
        ok = (isinstance(v, (int, float)) and v == v
              and (v > lo if open_lo else v >= lo) and v <= hi)
        if not ok:
            raise StartupError(f"option --{name.replace('_', '-')} = {v!r} is out of range "
                               f"{'(' if open_lo else '['}{lo:g}, {hi:g}]")


def _import_type(type_name: str):
    pkg, ns, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{ns}'), name)


class RecorderNode(Node):
    """Every topic of the graph, raw, into a rosbag2 directory (options: ``add_arguments``)."""

    def __init__(self, opts=None, **node_kwargs):
        super().__init__('recorder_node', **node_kwargs)
        _check_options(opts)
        out = getattr(opts, 'output', None) or datetime.now().strftime(
            'rosbag2_%Y_%m_%d-%H_%M_%S')
        self.dir = Path(out)
        # restarted into a directory that holds a recording: append a segment
        # <name>_<n+1>.mcap (listed after the others in metadata.yaml), never
        # overwrite what is there
        self.previous = None
        segment = 0
        existing = sorted(self.dir.glob('*.mcap')) if self.dir.is_dir() else []
        if existing or (self.dir / 'metadata.yaml').exists():
            self.previous = bag.read_previous_segments(self.dir) or {
                'files': [{'path': p.name, 'starting_time': {'nanoseconds_since_epoch': 0},
                           'duration': {'nanoseconds': 0}, 'message_count': 0}
                          for p in existing]}
            used = [int(m.group(1)) for p in existing
                    if (m := re.fullmatch(re.escape(self.dir.name) + r'_(\d+)\.mcap', p.name))]
            segment = max(used, default=len(existing) - 1) + 1
        self.segment = segment
        self.file_name = f'{self.dir.name}_{segment}.mcap'
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            self._file = open(self.dir / self.file_name, 'xb')
        except OSError as exc:
            raise StartupError(f'cannot record to {self.dir / self.file_name}: '
                               f'{exc.strerror or exc} (errno {exc.errno})') from None
        self.failed = None    # the OSError of a failing write: recording stopped
        self.n_lost = 0
        comp = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}[getattr(opts, 'compression', 'zstd')]
        self.writer = Writer(self._file, chunk_size=getattr(opts, 'chunk_size', 512 * 1024),
                             compression=comp)
        try:
            self.writer.start(profile='ros2', library='rfnn_control recorder_node')
        except OSError as exc:
            raise StartupError(f'cannot write {self.dir / self.file_name}: {exc}') from None
        self.custom = {'recorder': 'rfnn_control recorder_node'}
        meta_file = getattr(opts, 'metadata_file', None)
        if meta_file:
            try:
                meta = {str(k): str(v) for k, v in (yaml.safe_load(
                    Path(meta_file).read_text(encoding='utf-8')) or {}).items()}
            except (OSError, yaml.YAMLError, AttributeError) as exc:
                raise StartupError(f'--metadata-file {meta_file}: {exc}') from None
            self.writer.add_metadata('rfnn_control', meta)
            self.custom.update({f'rfnn_control.{k}': v for k, v in meta.items()})
        excl = getattr(opts, 'exclude', None)
        self.exclude = re.compile(excl) if excl else None
        self.topics = {}      # name -> dict(type, qos, type_hash, count, channel)
        self.schemas = {}     # type -> schema id
        self.skipped = set()
        self.t_first = None
        self.t_last = None
        self.closed = False
        # a recorder need not react at once: waking every few ms and taking all
        # that queued (depth 1000) costs far less CPU than a wake per message
        self.loop = NodeLoop(self, batch=getattr(opts, 'batch', 0.004))
        self.loop.every(getattr(opts, 'discovery_period', 0.1), self.discover)
        self.loop.every(0.5, self._flush)
        self.loop.every(2.0, self._write_metadata)
        self._write_metadata()
        self.discover()
        self._running = True
        self.get_logger().info(f'recording to {self.dir}'
                               + (f' (segment {self.segment}: the directory held a recording)'
                                  if self.segment else ''))

    # -- discovery --------------------------------------------------------------
    def discover(self):
        for topic, types in self.get_topic_names_and_types():
            if topic in self.topics or topic in self.skipped:
                continue
            if self.exclude is not None and self.exclude.search(topic):
                self.skipped.add(topic)
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            if not pubs:
                continue    # only subscribers so far: nothing to record yet
            self._subscribe(topic, types[0], pubs)

    def _subscribe(self, topic, type_name, pubs):
        try:
            msg_type = _import_type(type_name)
            if type_name not in self.schemas:
                self.schemas[type_name] = self.writer.register_schema(
                    type_name, 'ros2msg', bag.message_definition(type_name).encode())
        except (ImportError, AttributeError, ValueError, OSError) as exc:
            self.get_logger().error(f'cannot record {topic} ({type_name}): {exc}')
            self.skipped.add(topic)
            return
        # as rosbag2 does: match what the publishers offer
        reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs)
        latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in pubs)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE if reliable
                         else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                         else DurabilityPolicy.VOLATILE)
        offered = [bag.qos_profile_dict(
            ('reliable' if p.qos_profile.reliability == ReliabilityPolicy.RELIABLE
             else 'best_effort'),
            'transient_local' if p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
            else 'volatile', p.qos_profile.depth) for p in pubs]
        type_hash = str(getattr(pubs[0], 'topic_type_hash', '') or '')
        channel = self.writer.register_channel(
            topic, 'cdr', self.schemas[type_name],
            {'offered_qos_profiles': bag.qos_yaml(offered), 'topic_type_hash': type_hash})
        entry = {'name': topic, 'type': type_name, 'qos': offered, 'type_hash': type_hash,
                 'count': 0, 'channel': channel}
        self.topics[topic] = entry
        writer = self.writer

        def on_message(data, info, entry=entry, add=writer.add_message):
            if self.failed is not None:
                self.n_lost += 1
                return
            t = info.get('received_timestamp') or time.time_ns()
            try:
                add(entry['channel'], t, data, info.get('source_timestamp') or t, entry['count'])
            except OSError as exc:
                self._write_failed(exc, f"a {entry['name']} message")
                return
            entry['count'] += 1
            if self.t_first is None:
                self.t_first = t
            self.t_last = t

        sub = self.create_subscription(msg_type, topic, on_message, qos, raw=True)
        self.loop.add_subscription(sub, with_info=True)
        self.get_logger().info(f'recording {topic} [{type_name}]')

    # -- output ------------------------------------------------------------------
    def counts(self) -> dict:
        return {t: e['count'] for t, e in self.topics.items()}

    def _write_failed(self, exc, what):
        """
        Report a failed write (disk full, I/O error) at once, loudly, and stop.

        The messages from here on are not recorded, and the chunk being
        written when it failed is lost.
        """
        if self.failed is not None:
            return
        self.failed = exc
        n = sum(self.counts().values())
        self.get_logger().error(
            f'recording to {self.dir / self.file_name} FAILED writing {what}: '
            f'{exc.strerror or exc} (errno {exc.errno}); {n} messages were accepted, the '
            f'unwritten chunk is lost and nothing more is recorded; stopping (exit code 1)')
        self.loop.stop(1)

    def _flush(self):
        if not self.closed and self.failed is None:
            try:
                self._file.flush()
            except OSError as exc:
                self._write_failed(exc, 'buffered data')

    def _write_metadata(self):
        t0 = self.t_first or time.time_ns()
        dur = (self.t_last - self.t_first) if self.t_first is not None else 0
        try:
            bag.write_metadata(self.dir, self.file_name, list(self.topics.values()), t0, dur,
                               custom=self.custom, previous=self.previous)
        except OSError as exc:
            if self.failed is not None:
                return
            if getattr(self, '_running', False):
                self._write_failed(exc, 'metadata.yaml')
            else:
                raise StartupError(f"cannot write {self.dir / 'metadata.yaml'}: {exc}") from None

    def drain(self, seconds: float = 0.2):
        """Take what is still queued (after the publishers stopped)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.loop.spin_once(0.02)

    def close(self):
        if self.closed:
            return
        try:
            self.drain(0.1)
        except Exception:   # noqa: BLE001 - the context may be shut down already
            pass
        self.closed = True
        try:
            self.writer.finish()
            self._file.close()
        except OSError as exc:
            if self.failed is None:
                self._write_failed(exc, 'the end of the file (summary, footer)')
            try:
                self._file.close()
            except OSError:
                pass
        self._write_metadata()
        if self.failed is not None:
            print(f'recorder_node: the recording in {self.dir} is incomplete: {self.failed}; '
                  f'{self.n_lost} messages arrived after the failure and were not recorded',
                  file=sys.stderr, flush=True)
        total = sum(self.counts().values())
        print(f'recorder_node: wrote {total} messages on {len(self.topics)} topics to {self.dir}',
              file=sys.stderr, flush=True)
        for t, n in sorted(self.counts().items()):
            print(f'recorder_node:   {t}: {n}', file=sys.stderr, flush=True)


def main(argv=None):
    sys.exit(run_node(RecorderNode, 'recorder_node', argv, add_arguments))


if __name__ == '__main__':
    main()
