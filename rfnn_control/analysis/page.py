"""
Reports a person reads: one page, written as Markdown and as self-contained HTML.

A :class:`Page` is a list of blocks (findings, figures with captions, tables, Markdown)
that :meth:`Page.write` renders twice, ``NAME.md`` and ``NAME.html``; docs/analysis.md
("Reports") says what a page holds, and how a command makes one.
"""
from __future__ import annotations

import base64
from dataclasses import dataclass, field
import html
import math
import os
from pathlib import Path
import re

DOCS = Path(__file__).resolve().parents[2] / 'docs'
SECTION_CHARS = 6000       # a quoted docs section is cut here (the rest: in the file)
CSS = """
body{font-family:system-ui,sans-serif;max-width:1180px;margin:1.5em auto;padding:0 1em;
color:#222;line-height:1.45}
h1{font-size:1.6em;border-bottom:2px solid #ccc;padding-bottom:.2em}
h2{font-size:1.25em;margin-top:1.8em;border-bottom:1px solid #ddd}
h3{font-size:1.05em}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:.88em}
th,td{border:1px solid #ccc;padding:.25em .55em;text-align:left;vertical-align:top}
th{background:#f3f3f3}
div.wide{overflow-x:auto}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
code{background:#f5f5f5;padding:0 .2em;font-size:.92em}
figure{margin:1.2em 0 2em;padding:.6em;border:1px solid #e3e3e3;background:#fcfcfc}
figure img{max-width:100%;height:auto;display:block;margin:0 auto}
figcaption{margin-top:.5em;font-size:.92em}
table.paper{margin:0 0 .6em;font-size:.9em;width:100%}
table.paper th{width:22%;background:#eef3fb}
p.paperref{margin:0 0 .5em;font-size:.9em}
.skipped{color:#666;font-size:.88em}
ul.findings li{margin:.35em 0}
a.why{font-size:.85em;white-space:nowrap}
section.doc{border-left:3px solid #ddd;padding-left:1em;margin:1em 0;font-size:.92em}
.caption{font-size:.9em;color:#333}
"""


# -- the blocks ---------------------------------------------------------------------------
@dataclass
class Finding:
    """One sentence made from the data it states, and the docs section that explains it."""

    text: str
    doc: str | None = None      # "model.md#3-estimators-signs-from-the-lyapunov-function-choose"


@dataclass
class Interval:
    """A value with its confidence interval (e.g. a bootstrap 95 % CI of a median)."""

    value: float | None
    lo: float | None
    hi: float | None
    fmt: str = '.3g'
    percent: bool = False

    def text(self) -> str:
        """Return "v [lo, hi]" (or "v %" forms), '—' for a missing value."""
        def f(x):
            if x is None or not math.isfinite(x):
                return '—'
            return f'{100 * x:.3g}' if self.percent else format(x, self.fmt)
        unit = ' %' if self.percent else ''
        if self.value is None or not math.isfinite(self.value):
            return '—'
        return f'{f(self.value)}{unit} [{f(self.lo)}, {f(self.hi)}]'


@dataclass
class Column:
    """A table column: its name, its unit, and how its numbers are written."""

    name: str
    unit: str | None = None
    fmt: str = '.3g'

    def header(self) -> str:
        """Return the header cell, the unit in parentheses."""
        return f'{self.name} ({self.unit})' if self.unit else self.name


@dataclass
class Table:
    """A table: a title, columns with units, rows of cells, a note under it."""

    title: str | None
    columns: list
    rows: list
    note: str | None = None

    def cells(self) -> list:
        """Return the rows as strings (numbers formatted by their column)."""
        return [[cell_text(v, c.fmt) for v, c in zip(row, self.columns)] for row in self.rows]


@dataclass
class FigureBlock:
    """A PNG with its caption, the panels left out and why, and the paper's counterpart."""

    path: Path
    caption: str
    skipped: list = field(default_factory=list)
    paper: dict | None = None    # {'figure': 'Fig. 8 (a, b)', 'paper': '...', 'ours': '...'}
    alt: str | None = None


@dataclass
class Markdown:
    """Free Markdown (rendered to HTML by Python-Markdown with tables)."""

    text: str


@dataclass
class Heading:
    """A section heading."""

    text: str
    level: int = 2


def cell_text(v, fmt: str = '.3g') -> str:
    """
    Return a table cell's text.

    Parameters
    ----------
    v : object
        A number, an :class:`Interval`, a string, or None ('—').
    fmt : str
        The format of a number.

    Returns
    -------
    str
        The cell.

    """
    if v is None:
        return '—'
    if isinstance(v, Interval):
        return v.text()
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    if isinstance(v, float):
        return format(v, fmt) if math.isfinite(v) else '—'
    return str(v)


# -- docs sections ------------------------------------------------------------------------
def slug(heading: str) -> str:
    """
    Return a heading's anchor as GitHub writes it (lower case, punctuation out, spaces -).

    Parameters
    ----------
    heading : str
        The heading's text, without the #s.

    Returns
    -------
    str
        The anchor.

    """
    s = re.sub(r'[^\w\- ]', '', heading.strip().lower())
    return s.replace(' ', '-')


def doc_section(ref: str, docs: Path = DOCS):
    """
    Return the heading and Markdown of the docs section ``ref`` names.

    Parameters
    ----------
    ref : str
        "FILE.md#anchor" (docs/FILE.md, the heading whose :func:`slug` is anchor),
        or "FILE.md" for its first section.
    docs : pathlib.Path
        The docs directory.

    Returns
    -------
    tuple or None
        (heading, markdown text) — None when the file or the heading is not there.

    """
    name, _, anchor = ref.partition('#')
    path = docs / name
    if not path.is_file():
        return None
    lines = path.read_text(encoding='utf-8').splitlines()
    fence = False
    heads = []
    for i, line in enumerate(lines):
        if line.startswith('```'):
            fence = not fence
        m = None if fence else re.match(r'(#+)\s+(.*)', line)
        if m:
            heads.append((i, len(m.group(1)), m.group(2).strip()))
    for n, (i, level, text) in enumerate(heads):
        if not anchor or slug(text) == anchor:
            end = next((j for j, lv, _ in heads[n + 1:] if lv <= level), len(lines))
            return text, '\n'.join(lines[i + 1:end]).strip()
    return None


# -- the page ---------------------------------------------------------------------------
class Page:
    """
    The blocks of one report; :meth:`write` renders them as Markdown and HTML.

    Parameters
    ----------
    title : str
        The page's title (its ``#`` heading).
    docs : pathlib.Path, optional
        The docs directory the findings cite (default: the package's docs/).

    """

    def __init__(self, title: str, docs: Path = DOCS):
        self.title = title
        self.docs = Path(docs)
        self.blocks = []
        self.unresolved = []     # doc refs no docs section matches (a test keeps it empty)

    def heading(self, text: str, level: int = 2):
        """Add a section heading."""
        self.blocks.append(Heading(text, level))

    def text(self, md: str):
        """Add a paragraph (or any Markdown)."""
        self.blocks.append(Markdown(md))

    def findings(self, items, heading: str | None = 'Findings'):
        """Add findings: :class:`Finding` items (or plain strings, with no link)."""
        items = [f if isinstance(f, Finding) else Finding(str(f)) for f in items]
        if not items:
            return
        if heading:
            self.heading(heading)
        self.blocks.append(list(items))

    def table(self, table: Table):
        """Add a :class:`Table`."""
        self.blocks.append(table)

    def figure(self, path, caption: str, *, skipped=(), paper: dict | None = None,
               alt: str | None = None):
        """
        Add a figure.

        Parameters
        ----------
        path : str or pathlib.Path or None
            The PNG; None (a figure not drawn) adds only the ``skipped`` lines.
        caption : str
            What to look at (Markdown).
        skipped : sequence of str
            Panels or runs left out, each with its reason.
        paper : dict, optional
            ``figure`` (the paper's number), ``paper`` (its value or claim),
            ``ours`` (our value): shown beside the figure.
        alt : str, optional
            The image's alternative text (default: the caption's first sentence).

        """
        self.blocks.append(FigureBlock(Path(path) if path else None, caption, list(skipped),
                                       paper, alt))

    # -- Markdown ---------------------------------------------------------------------
    def _doc_link_md(self, ref: str, out_dir: Path) -> str:
        name, _, anchor = ref.partition('#')
        found = doc_section(ref, self.docs)
        label = f'docs/{name}' + (f' § {found[0]}' if found and anchor else '')
        if (self.docs / name).is_file():
            rel = os.path.relpath(self.docs / name, out_dir)
            return f'[{label}]({rel}{"#" + anchor if anchor else ""})'
        return label

    def to_markdown(self, out_dir) -> str:
        """
        Return the page as Markdown (figures linked by their names beside it).

        Parameters
        ----------
        out_dir : str or pathlib.Path
            Where the page is written (links are relative to it).

        Returns
        -------
        str
            The Markdown.

        """
        out_dir = Path(out_dir)
        L = [f'# {self.title}', '']
        for b in self.blocks:
            L += self._md_block(b, out_dir)
        return '\n'.join(L).rstrip() + '\n'

    def _md_block(self, b, out_dir):
        if isinstance(b, Heading):
            return ['#' * b.level + ' ' + b.text, '']
        if isinstance(b, Markdown):
            return [b.text.rstrip(), '']
        if isinstance(b, list):
            return [f'- {f.text}' + (f' ({self._doc_link_md(f.doc, out_dir)})' if f.doc else '')
                    for f in b] + ['']
        if isinstance(b, Table):
            L = [f'**{b.title}**', ''] if b.title else []
            L += ['| ' + ' | '.join(_md_cell(c.header()) for c in b.columns) + ' |',
                  '|' + '---|' * len(b.columns)]
            L += ['| ' + ' | '.join(_md_cell(x) for x in row) + ' |' for row in b.cells()]
            return L + ([''] + [b.note] if b.note else []) + ['']
        return self._md_figure(b, out_dir)

    def _md_figure(self, b: FigureBlock, out_dir):
        L = [_paper_line(b.paper), ''] if b.paper else []
        if b.path is not None:
            rel = os.path.relpath(b.path, out_dir)
            L += [f'![{_alt(b)}]({rel})', '']
        if b.caption:
            L += [b.caption, '']
        if b.skipped:
            L += ['Not drawn: ' + '; '.join(b.skipped) + '.', '']
        return L

    # -- HTML -------------------------------------------------------------------------
    def to_html(self, out_dir) -> str:
        """
        Return the page as one self-contained HTML document.

        Parameters
        ----------
        out_dir : str or pathlib.Path
            Where the page is written (unused by the HTML itself: figures are embedded).

        Returns
        -------
        str
            The HTML (figures as data URIs, cited docs sections in an appendix).

        """
        self.unresolved = []
        refs = []
        body = [f'<h1>{html.escape(self.title)}</h1>']
        for b in self.blocks:
            body.append(self._html_block(b, refs))
        body.append(self._appendix(refs))
        return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
                '<meta name="viewport" content="width=device-width, initial-scale=1">'
                f'<title>{html.escape(self.title)}</title><style>{CSS}</style></head>'
                '<body>\n' + '\n'.join(body) + '\n</body></html>\n')

    def _html_block(self, b, refs) -> str:
        if isinstance(b, Heading):
            return f'<h{b.level}>{_inline(b.text)}</h{b.level}>'
        if isinstance(b, Markdown):
            return _markdown(b.text)
        if isinstance(b, list):
            items = []
            for f in b:
                link = ''
                if f.doc:
                    if f.doc not in refs:
                        refs.append(f.doc)
                    link = (f' <a class="why" href="#{_doc_id(f.doc)}">'
                            f'why: docs/{html.escape(f.doc.partition("#")[0])}</a>')
                items.append(f'<li>{_inline(f.text)}{link}</li>')
            return '<ul class="findings">' + ''.join(items) + '</ul>'
        if isinstance(b, Table):
            return _html_table(b)
        return _html_figure(b)

    def _appendix(self, refs) -> str:
        if not refs:
            return ''
        parts = ['<h2>What the findings rest on (from the docs)</h2>']
        for ref in refs:
            found = doc_section(ref, self.docs)
            name = ref.partition('#')[0]
            if found is None:
                self.unresolved.append(ref)
                why = ('section not found: no heading with that anchor'
                       if (self.docs / name).is_file()
                       else 'section not found: the docs are not installed beside the package')
                parts.append(f'<section class="doc" id="{_doc_id(ref)}"><p>docs/'
                             f'{html.escape(ref)}: {why}.</p></section>')
                continue
            head, text = found
            cut = len(text) > SECTION_CHARS
            text = text[:SECTION_CHARS].rsplit('\n', 1)[0] if cut else text
            more = (f'<p><em>… continued in docs/{html.escape(name)}</em></p>' if cut else '')
            parts.append(f'<section class="doc" id="{_doc_id(ref)}"><h3>docs/{html.escape(name)}'
                         f' § {_inline(head)}</h3>{_markdown(text)}{more}</section>')
        return '\n'.join(parts)

    def write(self, out_dir, name: str = 'report') -> dict:
        """
        Write ``NAME.md`` and ``NAME.html`` into ``out_dir``.

        Parameters
        ----------
        out_dir : str or pathlib.Path
            The directory (its figures are read from there).
        name : str
            The file stem.

        Returns
        -------
        dict
            {'md': path, 'html': path}.

        """
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        md, page = out_dir / f'{name}.md', out_dir / f'{name}.html'
        md.write_text(self.to_markdown(out_dir), encoding='utf-8')
        page.write_text(self.to_html(out_dir), encoding='utf-8')
        return {'md': md, 'html': page}


# -- rendering helpers ---------------------------------------------------------------------
def _md_cell(s: str) -> str:
    return str(s).replace('|', '\\|').replace('\n', ' ')


def _alt(b: FigureBlock) -> str:
    """Return the image's alternative text: given, else the caption's bold head, else its start."""
    m = re.match(r'\*\*(.+?)\*\*', b.caption or '')
    text = b.alt or (m.group(1).rstrip('.:') if m else (b.caption or '').replace('*', '')[:100])
    return (text or b.path.stem).replace('[', '(').replace(']', ')')


def _paper_line(p: dict) -> str:
    out = [f"**{p['figure']}**" if p.get('figure') else '']
    if p.get('paper'):
        out.append(f"paper: {p['paper']}")
    if p.get('ours'):
        out.append(f"ours: {p['ours']}")
    return ' — '.join(x for x in out if x)


def _markdown(text: str) -> str:
    import markdown
    return markdown.markdown(text, extensions=['tables', 'fenced_code'])


def _inline(text: str) -> str:
    h = _markdown(text).strip()
    return h[3:-4] if h.startswith('<p>') and h.endswith('</p>') and h.count('<p>') == 1 else h


def _doc_id(ref: str) -> str:
    return 'doc-' + re.sub(r'[^a-z0-9-]+', '-', ref.lower())


def _is_number(s: str) -> bool:
    return bool(re.match(r'^[-+−]?[\d.]+(e[-+]?\d+)?( %)?( \[.*\])?$', s.strip()))


def _html_table(b: Table) -> str:
    head = ''.join(f'<th>{_inline(c.header())}</th>' for c in b.columns)
    rows = []
    for row in b.cells():
        rows.append('<tr>' + ''.join(
            f'<td class="num">{html.escape(x)}</td>' if _is_number(x) else f'<td>{_inline(x)}</td>'
            for x in row) + '</tr>')
    title = f'<p><strong>{_inline(b.title)}</strong></p>' if b.title else ''
    note = f'<p class="caption">{_inline(b.note)}</p>' if b.note else ''
    return (f'{title}<div class="wide"><table><thead><tr>{head}</tr></thead><tbody>'
            f'{"".join(rows)}</tbody></table></div>{note}')


def _html_paper(p: dict) -> str:
    """Return the paper's figure number, its value and ours as a small two-column table."""
    if not (p.get('paper') or p.get('ours')):
        return f'<p class="paperref"><strong>{_inline(p.get("figure") or "")}</strong></p>'
    rows = [(p.get('figure') or 'paper', p.get('paper'))]
    if p.get('ours'):
        rows.append(('ours', p['ours']))
    return ('<table class="paper">' + ''.join(
        f'<tr><th>{_inline(a)}</th><td>{_inline(b) if b else ""}</td></tr>' for a, b in rows)
        + '</table>')


def _html_figure(b: FigureBlock) -> str:
    parts = ['<figure>']
    if b.paper:
        parts.append(_html_paper(b.paper))
    if b.path is not None:
        data = base64.b64encode(Path(b.path).read_bytes()).decode('ascii')
        parts.append(f'<img alt="{html.escape(_alt(b))}" src="data:image/png;base64,{data}">')
    cap = []
    if b.caption:
        cap.append(_inline(b.caption))
    if b.skipped:
        cap.append('<div class="skipped">Not drawn: ' + html.escape('; '.join(b.skipped))
                   + '.</div>')
    if cap:
        parts.append('<figcaption>' + ''.join(cap) + '</figcaption>')
    parts.append('</figure>')
    return ''.join(parts)
