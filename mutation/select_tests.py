"""
The per-mutant test command: run only the tests that execute the mutated statement.

cosmic-ray runs one fixed command per session; this finds the mutated line by comparing
the module with its pristine copy, maps it to its statement, and runs the tests that the
coverage map (``run.py`` records it per test, unmutated) says execute that statement, in
the module's test order, stopping at the first failure. A statement run only at import
(a constant, a default argument) runs every test of the module; one that no test runs
survives without a run (reported as not covered).

Usage: python select_tests.py MAP.json MODULE PRISTINE -- PYTEST_ARGS...
"""
import json
import os
from pathlib import Path
import socket
import subprocess
import sys


def changed_lines(module: Path, pristine: Path) -> list:
    """Return the 1-based lines where ``module`` differs from ``pristine``."""
    a = pristine.read_text(encoding='utf-8').splitlines()
    b = module.read_text(encoding='utf-8').splitlines()
    return [i + 1 for i, (x, y) in enumerate(zip(a, b)) if x != y] or [min(len(a), len(b))]


def tests_for(cover: dict, lines: list):
    """Return the node ids to run for ``lines`` (None: all of them; []: none)."""
    statements = cover['statements']
    chosen = []
    for line in lines:
        stmt = max((s for s in statements if s <= line), default=None)
        if stmt is None:
            return None
        ids = cover['tests'].get(str(stmt))
        if ids is None:
            if stmt in cover['imported']:
                return None                 # executed at import only: every test depends
            continue
        chosen += [t for t in ids if t not in chosen]
    # then the rest of their files: a test module's cached run (lru_cache) is covered by
    # the first test that ran it only, and the others check the same run
    files = {t.split('::')[0] for t in chosen}
    rest = [t for t in cover['order'] if t.split('::')[0] in files and t not in chosen]
    return sorted(chosen, key=cover['order'].index) + rest


def main(argv) -> int:
    """Run the covering tests of the mutated line; return pytest's exit status."""
    split = argv.index('--')
    cover_path, module, pristine = argv[:split]
    pytest_args = argv[split + 1:]
    cover = json.loads(Path(cover_path).read_text(encoding='utf-8'))
    ids = tests_for(cover, changed_lines(Path(module), Path(pristine)))
    if ids == []:
        print('mutation: no test executes the mutated statement')
        return 0
    targets = cover['paths'] if ids is None else ids
    server = os.environ.get('MUTATION_FORKSERVER')
    if server:
        return run_forked(server, [*pytest_args, *targets])
    return subprocess.run([sys.executable, '-m', 'pytest', *pytest_args, *targets]).returncode


def run_forked(path: str, args: list) -> int:
    """Run pytest in the lane's warm server (forkserver.py) on this process's stdio."""
    sys.stdout.flush()
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as conn:
        try:
            conn.connect(path)
        except OSError:                 # no server: a cold run (a false kill would be worse)
            return subprocess.run([sys.executable, '-m', 'pytest', *args]).returncode
        request = json.dumps({'cwd': os.getcwd(), 'args': args}).encode()
        socket.send_fds(conn, [request], [0, 1, 2])
        answer = conn.recv(64)
    return int(answer) if answer else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
