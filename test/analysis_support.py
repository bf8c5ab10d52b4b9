"""Shared, cached inputs of the analysis tests: short in-process runs and their bags."""
from __future__ import annotations

import atexit
import functools
from pathlib import Path
import shutil
import tempfile

from rfnn_control.bag.reader import open_raw, typestore
from rfnn_control.bag.writer import write_bag
from rfnn_control.core.simulation import simulate

_ROOT = Path(tempfile.mkdtemp(prefix='rfnn_analysis_tests_'))
atexit.register(shutil.rmtree, _ROOT, ignore_errors=True)


@functools.lru_cache(maxsize=None)
def run(case='I', controller='RFNN_WDFO', duration=0.4):
    return simulate(case, controller, duration)


@functools.lru_cache(maxsize=None)
def bag(case='I', controller='RFNN_WDFO', duration=0.4, **kw) -> Path:
    """Return a rosbag2 directory written from the cached run (do not modify it: copy)."""
    name = f'{case}_{controller}_{duration}' + ''.join(f'_{k}' for k in sorted(kw))
    path = _ROOT / name
    if path.exists():
        shutil.rmtree(path)
    kw = {k: (list(v) if isinstance(v, tuple) else v) for k, v in kw.items()}
    return write_bag(run(case, controller, duration), path, **kw)


def mcap_of(bag_dir: Path) -> Path:
    return next(Path(bag_dir).glob('*.mcap'))


def rewrite_mcap(src, dst, *, chunk_size=64 * 1024, compression='zstd', rename=None,
                 metadata=None) -> Path:
    """
    Write the same messages again with the mcap library's own Writer.

    As a recorder built on mcap/mcap_ros2 would (zstd chunks), optionally with
    topics renamed.
    """
    from mcap.writer import CompressionType, Writer
    raw = open_raw(src)
    ts = typestore()
    rename = rename or {}
    with open(dst, 'wb') as f:
        w = Writer(f, chunk_size=chunk_size,
                   compression={'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                                '': CompressionType.NONE}[compression])
        w.start(profile='ros2', library='rfnn tests')
        if metadata:
            w.add_metadata('rfnn_control', metadata)
        channels = {}
        for topic, mtype in raw.topic_types.items():
            msgdef = ts.generate_msgdef(mtype, ros_version=2)[0]
            sid = w.register_schema(mtype, 'ros2msg', msgdef.encode())
            channels[topic] = w.register_channel(rename.get(topic, topic), 'cdr', sid)
        for topic, _, t, data in raw.messages:
            w.add_message(channels[topic], t, data, t)
        w.finish()
    return Path(dst)
