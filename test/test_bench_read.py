"""``rfnn bench read``: reading a bag beside rosbags' bare iteration of it."""
import json

import pytest
from rfnn_control.tools.cli import main

pytest.importorskip('rosbags')


def test_bench_read_reads_every_message_the_library_iterates(tmp_path, capsys):
    out = tmp_path / 'read.json'
    assert main(['bench', 'read', '--duration', '0.5', '--repeat', '1',
                 '--json', str(out)]) == 0
    res = json.loads(out.read_text())['read']
    printed = capsys.readouterr().out
    # both readers went through the same bag: the same messages, 6 per step and the chunks
    assert res['read_bag']['messages'] == res['iterate']['messages'] > 6 * 500
    assert res['read_bag']['arrays_mb'] > 0 and res['ratios']['wall_to_iteration'] > 0
    assert f"{res['read_bag']['messages']} messages" in printed and 'wall / floor' in printed


@pytest.mark.parametrize('argv,what', [(['--duration', 'nan'], '--duration nan'),
                                       (['--duration', '-1'], '--duration -1'),
                                       (['--bag', '/no/such/bag'], '--bag /no/such/bag')])
def test_bench_read_names_a_bad_argument(argv, what, capsys):
    assert main(['bench', 'read', *argv]) == 2
    assert what in capsys.readouterr().err


def test_bench_read_of_a_bag_its_floor_cannot_read_says_why(tmp_path, capsys):
    from analysis_support import bag, mcap_of
    killed = tmp_path / 'killed'
    killed.mkdir()
    data = mcap_of(bag()).read_bytes()
    (killed / 'killed_0.mcap').write_bytes(data[: len(data) // 2])
    assert main(['bench', 'read', '--bag', str(killed), '--repeat', '1']) == 2
    err = capsys.readouterr().err
    assert f'--bag {killed}:' in err and 'the floor needs a complete rosbag2 bag' in err
    assert 'Traceback' not in err
