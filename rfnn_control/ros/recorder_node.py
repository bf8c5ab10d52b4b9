"""
recorder_node: every topic of the graph into a rosbag2-style directory.

Messages are taken serialized and written as they came off the wire, with log
times on the sim clock (``bag.writer.SimLogClock``); what it subscribes, writes
and reports: docs/nodes.md, "recorder_node".
"""
from __future__ import annotations

from contextlib import suppress
from datetime import datetime
import importlib
import os
from pathlib import Path
import re
import sys
import time

from mcap.writer import CompressionType, Writer
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
import yaml

from .executor import NodeLoop
from .qos import to_profile
from .runtime import run_node, StartupError
from .. import interfaces as ifc
from ..bag import writer as bag

# each subscription's slack: a lockstep plant never waits for the recorder, and a KEEP_LAST
# reader drops its oldest unread message past its depth (the reader's DDS thread takes and
# acknowledges them while Python is behind). 100 s of a 1 kHz topic; only a backlog takes memory
DEPTH = 100_000
# the transport of the recorder's own participant, unless the user chose one: on Fast DDS's
# shared memory a loaded recorder lost blocks of reliable messages that were never repaired
# (docs/reliability.md, "The recorder's transport and depth")
TRANSPORT = ('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
# subscribed before their publishers exist: topic -> type (``--expect`` adds more)
EXPECTED = {**ifc.TOPICS, **ifc.OPTIONAL_TOPICS,
            ifc.ROBOT_DESCRIPTION: ifc.VISUALIZATION_TOPICS[ifc.ROBOT_DESCRIPTION]}
LATE_PLACEMENT_S = 0.5    # a message waiting for a later /clock is placed after this (wall)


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
    parser.add_argument('--expect', action='append', default=[], metavar='TOPIC=TYPE',
                        help='a topic to subscribe before it has a publisher, besides the '
                             "contract's (repeatable; e.g. "
                             '/plant_node/transition_event=lifecycle_msgs/msg/TransitionEvent)')
    parser.add_argument('--ready-file', default=None,
                        help='write this file once the expected topics are subscribed')
    parser.add_argument('--matched-file', default=None,
                        help='keep this file listing, per subscribed topic, the publishers '
                             "its subscription has matched ('TOPIC N' lines; rewritten when "
                             'they change): a start that needs them recorded waits on it')


# the recorder's options (it has no ROS parameters): name -> (lowest, highest, open below)
OPTION_RANGES = {'chunk_size': (1024, 1 << 30, False), 'batch': (0.0, 1.0, False),
                 'discovery_period': (0.0, 60.0, True)}


def _check_options(opts):
    """Refuse an option outside its range (as the other nodes' parameters), naming both."""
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


def _expected(opts) -> dict:
    """Return the topics to subscribe at once: the contract's and ``--expect``'s."""
    out = dict(EXPECTED)
    for spec in getattr(opts, 'expect', None) or []:
        topic, sep, type_name = spec.partition('=')
        if not sep or not topic.startswith('/') or type_name.count('/') != 2:
            raise StartupError(f'--expect {spec!r}: give TOPIC=pkg/msg/Type')
        out[topic] = type_name
    return out


def _contract_qos(topic: str) -> ifc.Qos:
    """Return the QoS to subscribe an expected topic with before its publisher is seen."""
    spec = ifc.QOS.get(topic) or ifc.VISUALIZATION_QOS.get(topic)
    if topic in (ifc.TRAJECTORY, ifc.POINT):
        spec = ifc.reference_qos(DEPTH)
    return spec or ifc.Qos('reliable', 'volatile', DEPTH)


def _event_node(data: bytes) -> str:
    """Return the node of a serialized ParameterEvent (stamp, then the node's name)."""
    try:
        n = int.from_bytes(data[12:16], 'little' if data[1] & 1 else 'big')
        return data[16:16 + n].rstrip(b'\0').decode('utf-8', 'replace')
    except (IndexError, ValueError):
        return '?'


class RecorderNode(Node):
    """Every topic of the graph, raw, into a rosbag2 directory (options: ``add_arguments``)."""

    def __init__(self, opts=None, **node_kwargs):
        super().__init__('recorder_node', **node_kwargs)
        _check_options(opts)
        expected = _expected(opts)
        out = getattr(opts, 'output', None) or datetime.now().strftime(
            'rosbag2_%Y_%m_%d-%H_%M_%S')
        self.dir = Path(out)
        self._open_segment()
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
        self._run_metadata(getattr(opts, 'metadata_file', None))
        excl = getattr(opts, 'exclude', None)
        self.exclude = re.compile(excl) if excl else None
        self.topics = {}      # name -> dict(type, qos, type_hash, count, channel)
        self.schemas = {}     # type -> schema id
        self.skipped = set()
        self.t_first = None   # the earliest and latest log time written
        self.t_last = None
        self.clock = bag.SimLogClock()
        self.first_seq = {}   # (topic, node or '') -> the first publication sequence number
        self.missed = {}      # the same key -> messages published before the first one here
        self.closed = False
        self.matched_file = getattr(opts, 'matched_file', None)
        self._matched = None       # the counts last written to matched_file
        # a recorder need not react at once: waking every few ms and taking all
        # that queued (depth 1000) costs far less CPU than a wake per message
        self.loop = NodeLoop(self, batch=getattr(opts, 'batch', 0.004))
        self.loop.every(getattr(opts, 'discovery_period', 0.1), self.discover)
        self.loop.every(0.5, self._flush)
        self.loop.every(2.0, self._write_metadata)
        self._write_metadata()
        for topic, type_name in expected.items():
            if self.exclude is None or not self.exclude.search(topic):
                self._subscribe(topic, type_name, None)
        self.discover()
        self._running = True
        ready = getattr(opts, 'ready_file', None)
        if ready:    # written whole, then renamed: a reader never sees half of it
            Path(ready + '.tmp').write_text(' '.join(sorted(self.topics)) + '\n')
            os.replace(ready + '.tmp', ready)
        self.get_logger().info(f'recording to {self.dir}'
                               + (f' (segment {self.segment}: the directory held a recording)'
                                  if self.segment else ''))

    def _open_segment(self):
        """Open the MCAP file: a new segment <name>_<n+1> in a directory holding a recording."""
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

    def _run_metadata(self, meta_file):
        """Store ``--metadata-file``'s mapping as custom_data and as an MCAP metadata record."""
        if not meta_file:
            return
        try:
            meta = {str(k): str(v) for k, v in (yaml.safe_load(
                Path(meta_file).read_text(encoding='utf-8')) or {}).items()}
        except (OSError, yaml.YAMLError, AttributeError) as exc:
            raise StartupError(f'--metadata-file {meta_file}: {exc}') from None
        self.writer.add_metadata('rfnn_control', meta)
        self.custom.update({f'rfnn_control.{k}': v for k, v in meta.items()})

    # -- discovery --------------------------------------------------------------
    def discover(self):
        for entry in list(self.topics.values()):
            if entry.get('resubscribe'):
                self._resubscribe(entry)
        if self.matched_file:
            self._write_matched()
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

    def _write_matched(self):
        """Write ``--matched-file``: the publishers each subscription has matched, if changed."""
        counts = {t: e['sub'].get_publisher_count() for t, e in self.topics.items()
                  if 'sub' in e}
        if counts == self._matched:
            return
        self._matched = counts
        tmp = self.matched_file + '.tmp'     # written whole, then renamed
        Path(tmp).write_text(''.join(f'{t} {n}\n' for t, n in sorted(counts.items())))
        os.replace(tmp, self.matched_file)

    def _subscribe(self, topic, type_name, pubs):
        """Subscribe ``topic`` with its publishers' QoS (``pubs``), else the contract's."""
        try:
            msg_type = _import_type(type_name)
            if type_name not in self.schemas:
                self.schemas[type_name] = self.writer.register_schema(
                    type_name, 'ros2msg', bag.message_definition(type_name).encode())
        except (ImportError, AttributeError, ValueError, OSError) as exc:
            self.get_logger().error(f'cannot record {topic} ({type_name}): {exc}')
            self.skipped.add(topic)
            return
        entry = {'name': topic, 'type': type_name, 'qos': [], 'type_hash': '', 'count': 0,
                 'channel': None, 'publishers': 0, 'check': True, 'msg_type': msg_type}
        self.topics[topic] = entry

        def on_message(data, info, entry=entry):
            if self.failed is not None:
                self.n_lost += 1
                return
            # when it was sent: causal across topics (a command is sent after the
            # /clock of the state it answers, before the next one in lockstep),
            # where arrival at the recorder is not
            sent = (info.get('source_timestamp') or info.get('received_timestamp')
                    or time.time_ns())
            if entry['channel'] is None and not self._open_channel(entry):
                return
            if entry['check']:
                self._check_sequence(entry, data, info.get('publication_sequence_number'))
            self._write(self.clock.place(entry['name'], data, sent, (entry, data, sent)))

        entry['on_message'] = on_message
        self._create(entry, pubs)
        self.get_logger().info(f'recording {topic} [{type_name}]'
                               + (' (expected: subscribed before its publishers)'
                                  if pubs is None else ''))

    def _create(self, entry, pubs):
        """Subscribe ``entry`` with its publishers' QoS (``pubs``), else the contract's."""
        if pubs is None:
            spec = _contract_qos(entry['name'])
            reliable, latched = spec.reliability == 'reliable', spec.durability != 'volatile'
        else:    # as rosbag2 does: match what the publishers offer
            reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs)
            latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                          for p in pubs)
        qos = to_profile(ifc.Qos('reliable' if reliable else 'best_effort',
                                 'transient_local' if latched else 'volatile', DEPTH))
        # subscribed before its publishers with the contract's QoS, a topic may meet one
        # that offers less (a best-effort joint_state publisher): taken again at the next
        # discovery with what the publishers offer, as rosbag2 subscribes
        events = SubscriptionEventCallbacks(
            incompatible_qos=lambda info, entry=entry: entry.update(resubscribe=True))
        entry['sub'] = self.create_subscription(entry['msg_type'], entry['name'],
                                                entry['on_message'], qos, raw=True,
                                                event_callbacks=events)
        self.loop.add_subscription(entry['sub'], with_info=True)

    def _resubscribe(self, entry):
        """Subscribe ``entry`` again with its publishers' QoS (one of them was incompatible)."""
        entry['resubscribe'] = False
        pubs = self.get_publishers_info_by_topic(entry['name'])
        if not pubs:
            return
        old = entry['sub']
        self.loop.remove_subscription(old)
        self.destroy_subscription(old)
        self._create(entry, pubs)
        self.get_logger().warning(
            f"{entry['name']}: a publisher offers a QoS the contract's subscription cannot "
            'match; subscribed again with what the publishers offer (as rosbag2 does)')

    def _open_channel(self, entry) -> bool:
        """Register the topic's MCAP channel at its first message, with its publishers' QoS."""
        pubs = self.get_publishers_info_by_topic(entry['name'])
        entry['publishers'] = len(pubs)
        entry['qos'] = [bag.qos_profile_dict(
            ('reliable' if p.qos_profile.reliability == ReliabilityPolicy.RELIABLE
             else 'best_effort'),
            'transient_local' if p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
            else 'volatile', p.qos_profile.depth) for p in pubs]
        entry['type_hash'] = str(getattr(pubs[0], 'topic_type_hash', '') or '') if pubs else ''
        try:
            entry['channel'] = self.writer.register_channel(
                entry['name'], 'cdr', self.schemas[entry['type']],
                {'offered_qos_profiles': bag.qos_yaml(entry['qos']),
                 'topic_type_hash': entry['type_hash']})
        except OSError as exc:
            self._write_failed(exc, f"the channel of {entry['name']}")
            return False
        return True

    def _check_sequence(self, entry, data, seq):
        """Count what a publisher sent before its first message here (its sequence number - 1)."""
        topic = entry['name']
        # one publisher's numbers say it all at its first message; the events' nodes each
        entry['check'] = topic == ifc.PARAMETER_EVENTS
        if not seq:
            return
        key = (topic, _event_node(data) if topic == ifc.PARAMETER_EVENTS else '')
        if key in self.first_seq:
            return
        self.first_seq[key] = seq
        # several publishers of one topic interleave their numbers: only a single one's say
        if seq > 1 and (key[1] or entry['publishers'] == 1):
            self.missed[key] = seq - 1

    def _write(self, placed):
        """Write messages placed on the sim clock: [((entry, data, publish ns), log ns)]."""
        add = self.writer.add_message
        for (entry, data, published), t in placed:
            if self.failed is not None:
                self.n_lost += 1
                continue
            try:
                add(entry['channel'], t, data, published, entry['count'])
            except OSError as exc:
                self._write_failed(exc, f"a {entry['name']} message")
                continue
            entry['count'] += 1
            if self.t_first is None:        # per message: two compares (docs/performance.md)
                self.t_first = self.t_last = t
            elif t > self.t_last:
                self.t_last = t
            elif t < self.t_first:
                self.t_first = t

    # -- output ------------------------------------------------------------------
    def counts(self) -> dict:
        return {t: e['count'] for t, e in self.topics.items() if e['channel'] is not None}

    def _write_failed(self, exc, what):
        """Report a failed write (disk full, I/O error) at once, loudly, and stop recording."""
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
            # a stalled clock: place what waits for a later one
            self._write(self.clock.flush(time.time_ns() - int(LATE_PLACEMENT_S * 1e9)))
            try:
                self._file.flush()
            except OSError as exc:
                self._write_failed(exc, 'buffered data')

    def _write_metadata(self):
        t0 = self.t_first or 0
        dur = (self.t_last - self.t_first) if self.t_first is not None else 0
        topics = [e for e in self.topics.values() if e['channel'] is not None]
        try:
            bag.write_metadata(self.dir, self.file_name, topics, t0, dur,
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
        with suppress(Exception):   # the context may be shut down already
            self.drain(0.1)
        self._write(self.clock.flush())
        self._report_missed()
        self.closed = True
        try:
            self.writer.finish()
            self._file.close()
        except OSError as exc:
            if self.failed is None:
                self._write_failed(exc, 'the end of the file (summary, footer)')
            with suppress(OSError):
                self._file.close()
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

    def _report_missed(self):
        """Say which publishers sent messages before the recorder had them (and store it)."""
        if not self.missed:
            return
        text = {f'{t} from {n}' if n else t: c for (t, n), c in sorted(self.missed.items())}
        self.custom['rfnn_control.missed'] = yaml.safe_dump(text, sort_keys=False)
        for what, n in text.items():
            print(f'recorder_node: missed {n} message(s) of {what}: published before the '
                  'recorder was subscribed (its first one here had sequence number '
                  f'{n + 1})', file=sys.stderr, flush=True)


def main(argv=None):
    """Run the recorder (``FASTDDS_BUILTIN_TRANSPORTS`` UDPv4 unless set: ``TRANSPORT``)."""
    os.environ.setdefault(*TRANSPORT)        # read when rclpy creates the participant
    sys.exit(run_node(RecorderNode, 'recorder_node', argv, add_arguments))


if __name__ == '__main__':
    main()
