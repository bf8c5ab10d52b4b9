"""
The report pages a person reads: written by each command, checked in a real browser.

Each page — ``rfnn analyze`` (report.html), ``rfnn compare`` (compare.html),
``rfnn reproduce`` (report.html) and ``rfnn study`` (report.html) — is made
from short runs, then rendered by headless Chromium (Debian's ``chromium``,
driven over the DevTools protocol: test/browser_support.py). A reader's
browser must load every image, request nothing from the network and log no
console error. The screenshots are kept under runs/test-artefacts/browser/
(or $RFNN_TEST_ARTEFACTS/browser/). Where Chromium is absent the browser test
skips and says why; the page checks that need no browser still run.
"""
from __future__ import annotations

from html import escape
import re
import subprocess
import sys

from analysis_support import bag
import browser_support
import pytest
from rfnn_control.tools.cli import main

STUDY = """
name: pages
duration: 0.6
cases: [I]
controllers: [RFNN_WDFO, PID_FF]
monte_carlo:
  n: 4
  seed: 3
  parameters:
    plant_node.sigma0: {uniform: [0.7, 1.3], relative: true}
seeds: [1]
report:
  - {kind: ecdf, metric: rms_after_2}
  - {kind: win_rate, metric: rms_after_2, pairs: [[RFNN_WDFO, PID_FF]]}
  - {kind: divergence}
"""


@pytest.fixture(scope='module')
def pages(tmp_path_factory):
    """Write the four pages from short runs; return {name: html path}."""
    root = tmp_path_factory.mktemp('pages')
    out = {}
    assert main(['analyze', str(bag('I', 'RFNN_WDFO', 0.8)), '--out', str(root / 'analyze'),
                 '--transient', '0.3']) == 0
    out['analyze'] = root / 'analyze' / 'report.html'
    assert main(['compare', str(bag('I', 'RFNN', 0.8)), str(bag('I', 'RFNN_WDFO', 0.8)),
                 '--out', str(root / 'compare'), '--transient', '0.3']) == 0
    out['compare'] = root / 'compare' / 'compare.html'
    proc = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', 'reproduce',
                           '--out', str(root / 'reproduce'), '--duration', '0.3', '--no-beyond',
                           '--no-progress'], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    out['reproduce'] = root / 'reproduce' / 'report.html'
    spec = root / 'pages.yaml'
    spec.write_text(STUDY)
    assert main(['study', str(spec), '--out', str(root / 'study'), '--workers', '1',
                 '--no-progress']) == 0
    out['study'] = root / 'study' / 'report.html'
    return out


@pytest.fixture(scope='module')
def browser():
    exe = browser_support.chromium()
    if exe is None:
        pytest.skip('no chromium on PATH (Debian: apt-get install chromium; .ci/run installs '
                    'it where apt works): the pages are not rendered')
    b = browser_support.Browser(exe)
    yield b
    b.close()


PAGES = ('analyze', 'compare', 'reproduce', 'study')


@pytest.mark.parametrize('name', PAGES)
def test_a_browser_loads_every_figure_of_the_page_offline_without_errors(pages, browser, name):
    page = pages[name]
    shot = browser_support.artefact_dir() / f'{name}.png'
    seen = browser.render(page, shot)
    print(f'screenshot: {shot}')
    html = page.read_text(encoding='utf-8')
    n_img = html.count('<img ')
    assert n_img >= (1 if name == 'study' else 3) and len(seen['images']) == n_img
    for img in seen['images']:
        assert img['complete'] and img['width'] > 100 and img['height'] > 100, img
        assert img['src'].startswith('data:image/png;base64,')
    assert seen['remote'] == [], seen['remote']
    assert seen['errors'] == [], seen['errors']
    assert seen['title'] and f'<title>{escape(seen["title"])}</title>' in html
    assert shot.stat().st_size > 20_000       # a page with figures, not a blank one


@pytest.mark.parametrize('name', PAGES)
def test_each_page_is_one_file_whose_markdown_twin_says_the_same(pages, name):
    html = pages[name].read_text(encoding='utf-8')
    md = pages[name].with_suffix('.md').read_text(encoding='utf-8')
    # self-contained: no address to fetch, no script
    assert not re.search(r'(src|href)="(https?:|//)', html)
    assert '<script' not in html and '<link ' not in html
    # the same figures: one <img> per image of the Markdown, each embedded
    assert html.count('<img ') == len(re.findall(r'!\[[^\]]*\]\([^)]+\.png\)', md))
    for png in re.findall(r'!\[[^\]]*\]\(([^)]+\.png)\)', md):
        assert (pages[name].parent / png).is_file()
    # findings: every one links to a docs section, quoted in the page's appendix
    assert '## Findings' in md and '<ul class="findings">' in html
    for anchor in re.findall(r'<a class="why" href="#([^"]+)"', html):
        section = re.search(rf'<section class="doc" id="{anchor}">(.*?)</section>', html, re.S)
        assert section and 'section not found' not in section.group(1), anchor
    # no raw dict, no unexplained NaN
    assert not re.search(r'\{"', md) and not re.search(r'\bnan\b', md, re.I)


def test_the_reproduce_page_puts_each_figure_beside_the_papers_number_and_value(pages):
    md = pages['reproduce'].with_suffix('.md').read_text(encoding='utf-8')
    html = pages['reproduce'].read_text(encoding='utf-8')
    for fig in ('Fig. 1', 'Fig. 7 (a)–(l)', 'Fig. 8 (a, b)', 'Fig. 9', 'Fig. 10 (a)–(d)',
                'Fig. 12 (a)–(i)', 'Fig. 13'):
        assert f"**the paper's {fig}**" in md, fig
    assert html.count('<table class="paper">') == md.count("**the paper's ")
    # Table 3's values from the paper, beside ours
    assert 'Table 3 RMS 0.000173 / 2.93e-06 rad' in md
    assert '% of RFNN' in md and 'reduction' in md


def test_the_study_page_states_intervals_and_the_comparisons_the_spec_names(pages):
    md = pages['study'].with_suffix('.md').read_text(encoding='utf-8')
    assert re.search(r'RFNN_WDFO (beats|loses to|is not told apart from) PID_FF — lower '
                     r'rms_after_2 in [\d.]+ % \[[\d.]+, [\d.]+\] of 4 paired runs', md)
    assert re.search(r'median RMS y1, link 1 \(rad\)', md)
    assert re.search(r'\d\.?\d*e-\d+ \[\d\.?\d*e-\d+, \d\.?\d*e-\d+\]', md)   # value [lo, hi]
    # no run diverged: the divergence chart is not drawn, a line says why
    assert 'Not drawn: the chart: no run diverged or failed (0 of 8).' in md
    assert 'divergence.png' not in md
