"""
A page rendered in headless Chromium through the DevTools protocol (websocket-client).

:class:`Browser` starts Debian's ``chromium`` with a new empty profile and every
background service off (this machine's closed network refuses them), attaches
to its one tab over the DevTools websocket and :meth:`Browser.render` loads a
page and returns what a reader's browser saw: the URLs it requested, console
errors and exceptions, every image's natural size, and a full-page PNG
screenshot. No browser download: only ``/usr/bin/chromium`` and the pinned
websocket-client.
"""
from __future__ import annotations

import base64
import json
import os
from pathlib import Path
import re
import shutil
import subprocess
import tempfile
import time
import urllib.request

FLAGS = ('--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
         '--disable-background-networking', '--disable-component-update', '--disable-sync',
         '--disable-extensions', '--disable-default-apps', '--mute-audio',
         '--remote-debugging-port=0', '--remote-allow-origins=*')
LISTENING = re.compile(r'DevTools listening on (ws://\S+)')
LOCAL_SCHEMES = ('file:', 'data:', 'about:', 'chrome-error:')


def chromium() -> str | None:
    """Return the Chromium executable on PATH, or None."""
    return shutil.which('chromium') or shutil.which('chromium-browser')


class Browser:
    """One headless Chromium and its one tab, driven over the DevTools websocket."""

    def __init__(self, exe: str, timeout: float = 60.0):
        import websocket
        self.timeout = timeout
        self.profile = tempfile.mkdtemp(prefix='rfnn-chromium-')
        self.proc = subprocess.Popen([exe, *FLAGS, f'--user-data-dir={self.profile}',
                                      'about:blank'],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True)
        browser_ws = self._listening()
        port = browser_ws.split(':')[2].split('/')[0]
        page = self._page_target(port)
        self.ws = websocket.create_connection(page, timeout=timeout, suppress_origin=True)
        self.next_id = 0
        self.events = []
        for domain in ('Page', 'Network', 'Runtime', 'Log'):
            self.call(f'{domain}.enable')

    def _listening(self) -> str:
        """Read Chromium's stderr until it says where DevTools listens."""
        deadline = time.monotonic() + self.timeout
        lines = []
        while time.monotonic() < deadline:
            line = self.proc.stderr.readline()
            if not line:
                break
            lines.append(line)
            m = LISTENING.search(line)
            if m:
                return m.group(1)
        self.close()
        raise RuntimeError('chromium did not open its DevTools port: ' + ''.join(lines)[-2000:])

    def _page_target(self, port: str) -> str:
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            with urllib.request.urlopen(f'http://127.0.0.1:{port}/json/list',
                                        timeout=self.timeout) as r:
                pages = [t for t in json.load(r) if t.get('type') == 'page']
            if pages:
                return pages[0]['webSocketDebuggerUrl']
            time.sleep(0.05)    # the first tab opens a moment after the port
        raise RuntimeError('chromium opened no page target')

    def call(self, method: str, **params):
        """Send one DevTools command and return its result (events meanwhile are kept)."""
        self.next_id += 1
        mid = self.next_id
        self.ws.send(json.dumps({'id': mid, 'method': method, 'params': params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get('id') == mid:
                if 'error' in msg:
                    raise RuntimeError(f'{method}: {msg["error"]}')
                return msg.get('result', {})
            if 'method' in msg:
                self.events.append(msg)

    def _wait_event(self, method: str):
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            for i, e in enumerate(self.events):
                if e['method'] == method:
                    return self.events.pop(i)
            msg = json.loads(self.ws.recv())
            if 'method' in msg:
                self.events.append(msg)
        raise TimeoutError(f'no {method} within {self.timeout:g} s')

    def render(self, page: Path, screenshot: Path) -> dict:
        """
        Load ``page`` and return what the browser saw.

        Parameters
        ----------
        page : pathlib.Path
            The HTML file.
        screenshot : pathlib.Path
            Where the full-page PNG goes.

        Returns
        -------
        dict
            ``requests`` (every URL asked for), ``remote`` (those not file:/data:),
            ``errors`` (console errors, exceptions, error log entries, failed loads),
            ``images`` (src prefix, complete, natural width and height),
            ``title``, ``screenshot``.

        """
        self.events.clear()
        self.call('Page.navigate', url=Path(page).resolve().as_uri())
        self._wait_event('Page.loadEventFired')
        images = self.call('Runtime.evaluate', returnByValue=True, expression=(
            'Array.from(document.images).map(i => ({src: i.src.slice(0, 40), '
            'complete: i.complete, width: i.naturalWidth, height: i.naturalHeight}))'
        ))['result']['value']
        title = self.call('Runtime.evaluate', expression='document.title',
                          returnByValue=True)['result']['value']
        height = self.call('Runtime.evaluate', returnByValue=True,
                           expression='document.documentElement.scrollHeight')['result']['value']
        self.call('Emulation.setDeviceMetricsOverride', width=1280,
                  height=min(int(height), 16000), deviceScaleFactor=1, mobile=False)
        shot = self.call('Page.captureScreenshot', format='png', captureBeyondViewport=True)
        self.call('Emulation.clearDeviceMetricsOverride')
        screenshot = Path(screenshot)
        screenshot.parent.mkdir(parents=True, exist_ok=True)
        screenshot.write_bytes(base64.b64decode(shot['data']))
        requests = [e['params']['request']['url'][:100] for e in self.events
                    if e['method'] == 'Network.requestWillBeSent']
        return {'requests': requests,
                'remote': [u for u in requests if not u.startswith(LOCAL_SCHEMES)],
                'errors': self._errors(), 'images': images, 'title': title,
                'screenshot': screenshot}

    def _errors(self) -> list:
        out = []
        for e in self.events:
            p = e['params']
            if e['method'] == 'Runtime.consoleAPICalled' and p['type'] in ('error', 'assert'):
                out.append('console: ' + ' '.join(str(a.get('value', a.get('description')))
                                                  for a in p['args']))
            elif e['method'] == 'Runtime.exceptionThrown':
                out.append('exception: ' + p['exceptionDetails'].get('text', ''))
            elif e['method'] == 'Log.entryAdded' and p['entry']['level'] == 'error':
                out.append(f"log: {p['entry']['text']} {p['entry'].get('url', '')}")
            elif e['method'] == 'Network.loadingFailed':
                out.append(f"load failed: {p.get('errorText')}")
        return out

    def close(self):
        """End the browser and remove its profile."""
        try:
            if getattr(self, 'ws', None):
                try:
                    self.call('Browser.close')
                except Exception:   # noqa: BLE001 (closing anyway)
                    pass
                self.ws.close()
        finally:
            if self.proc.poll() is None:
                self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
            shutil.rmtree(self.profile, ignore_errors=True)


def artefact_dir() -> Path:
    """Where the screenshots are kept: $RFNN_TEST_ARTEFACTS, else runs/test-artefacts/browser."""
    base = os.environ.get('RFNN_TEST_ARTEFACTS')
    repo = Path(__file__).resolve().parent.parent
    root = Path(base) if base else repo / 'runs' / 'test-artefacts'
    return root / 'browser'
