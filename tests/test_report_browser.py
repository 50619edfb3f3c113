"""report.html in a real browser: Debian's Chromium, headless, opens the report that eyehand_report makes from a
small run folder (an eval_combined results file and a bag, made by tests/test_report.py's helpers), and
- every <img> loaded: a copy of the page carries a script that, after the window's load event, writes the
  images whose naturalWidth is 0 into the page, and Chromium's --dump-dom hands the page back;
- its screenshot (1280 x 2000) is not blank: many distinct colours, a fair share of non-white pixels.
Both checks are shown to fail: on a page with a missing and a corrupt image, and on an empty page.

Chromium is not skipped for: scripts/test.sh installs it (apt-get, as root) when /usr/bin/chromium is missing,
and without it these tests fail. docs/report_screenshot.png is this test's screenshot:
EYEHAND_REPORT_SCREENSHOT=docs/report_screenshot.png .venv/bin/python -m pytest tests/test_report_browser.py"""
import json
import os
import re
import shutil
import signal
import subprocess

import numpy as np
import pytest

from conftest import ROOT
from test_report import combined_results, report, small_bag

CHROMIUM = os.environ.get('EYEHAND_CHROMIUM', '/usr/bin/chromium')
# as root on a machine without a display, bus or network (the flags of the machine notes)
CHROMIUM_FLAGS = ('--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
                  '--disable-background-networking', '--disable-component-update', '--disable-sync',
                  '--hide-scrollbars', '--mute-audio')
CHROMIUM_TIMEOUT_S = 120
WINDOW = (1280, 2000)
CHECK_ID = 'eyehand-image-check'
IMAGE_CHECK = f'''<script>
window.addEventListener('load', function () {{
  var images = Array.prototype.slice.call(document.images);
  var broken = images.filter(function (i) {{ return !i.complete || i.naturalWidth === 0; }})
                     .map(function (i) {{ return i.alt || i.getAttribute('src').slice(0, 60); }});
  var out = document.createElement('pre');
  out.id = '{CHECK_ID}';
  out.textContent = JSON.stringify({{images: images.length, broken: broken}});
  document.body.appendChild(out);
}});
</script>'''
# a page that shows anything has hundreds of colours (antialiased text, figures); an empty one has one
MIN_COLOURS = 64
MIN_INKED_FRACTION = 0.03

pytestmark = [pytest.mark.processes, pytest.mark.timeout(300)]


@pytest.fixture(scope='module')
def chromium():
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        pytest.fail(f'{CHROMIUM} not found: the browser test needs Debian\'s chromium (apt-get install -y chromium; '
                    'scripts/test.sh installs it when run as root)')
    return CHROMIUM


def run_chromium(chromium, page, workdir, *args):
    """Chromium on a file, in its own session (killed whole on a timeout), with a fresh profile."""
    profile = workdir / f'profile-{len(list(workdir.glob("profile-*")))}'
    argv = [chromium, *CHROMIUM_FLAGS, f'--user-data-dir={profile}', *args, page.resolve().as_uri()]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                            text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=CHROMIUM_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f'chromium did not finish on {page} within {CHROMIUM_TIMEOUT_S} s')
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    assert proc.returncode == 0, f'chromium exited {proc.returncode} on {page}: {err[-2000:]}'
    return out


def image_check(chromium, page, workdir):
    """{'images': N, 'broken': [alt or src of each image that did not load]}, as Chromium saw the page. The
    copy with the check script lies beside the page, so relative sources resolve as in the page."""
    html = page.read_text()
    checked = page.with_name(page.stem + '.checked.html')
    checked.write_text(html.replace('</body>', IMAGE_CHECK + '</body>') if '</body>' in html else html + IMAGE_CHECK)
    dom = run_chromium(chromium, checked, workdir, '--dump-dom')
    found = re.search(f'<pre id="{CHECK_ID}">(.*?)</pre>', dom, re.S)
    assert found, f'the image check did not run in chromium on {page}; page as dumped: {dom[-1000:]!r}'
    return json.loads(found.group(1).replace('&quot;', '"').replace('&amp;', '&'))


def screenshot(chromium, page, workdir):
    png = workdir / (page.stem + '.png')
    run_chromium(chromium, page, workdir, f'--screenshot={png}', f'--window-size={WINDOW[0]},{WINDOW[1]}')
    assert png.is_file(), f'chromium wrote no screenshot of {page}'
    return png


def ink(png):
    """(distinct colours, fraction of pixels not near white) of a screenshot."""
    from matplotlib.image import imread

    pixels = (imread(png)[..., :3] * 255).round().astype(np.uint8)
    assert pixels.shape[:2] == (WINDOW[1], WINDOW[0]), f'{png} is {pixels.shape[1]}x{pixels.shape[0]}'
    rgb = pixels.astype(np.uint32)
    colours = len(np.unique((rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]))
    inked = float(np.mean(pixels.min(axis=-1) < 240))
    return colours, inked


@pytest.fixture(scope='module')
def report_page(tmp_path_factory):
    """report.html of a run_graph.sh-like run folder: two eval_combined trials and a small bag of trial 0."""
    run_dir = tmp_path_factory.mktemp('browser') / 'runs' / '20261215-000000'
    run_dir.mkdir(parents=True)
    combined_results(run_dir / 'combined.json')
    small_bag(run_dir / 'bag')
    done = report(run_dir, cwd=run_dir.parent)
    assert done.returncode == 0, done.stderr
    return run_dir / 'report.html'


def test_every_figure_of_the_report_loads_in_chromium(chromium, report_page, tmp_path):
    sources = re.findall(r'<img [^>]*src="([^"]*)"', report_page.read_text())
    assert len(sources) == 4, sources   # saccades, success against region, saccade path, outcomes
    check = image_check(chromium, report_page, tmp_path)
    assert check == {'images': 4, 'broken': []}, check


def test_the_report_is_not_blank_in_chromium(chromium, report_page, tmp_path):
    png = screenshot(chromium, report_page, tmp_path)
    colours, inked = ink(png)
    assert colours >= MIN_COLOURS and inked >= MIN_INKED_FRACTION, (colours, inked)
    target = os.environ.get('EYEHAND_REPORT_SCREENSHOT')
    if target:
        shutil.copyfile(png, ROOT / target)


def test_a_missing_or_corrupt_image_is_reported_broken(chromium, report_page, tmp_path):
    figure = re.search(r'src="(data:image/png;base64,[^"]*)"', report_page.read_text()).group(1)
    page = tmp_path / 'broken.html'
    page.write_text(f'<!DOCTYPE html><html><body><img alt="good" src="{figure}">'
                    '<img alt="missing" src="no_such_figure.png">'
                    '<img alt="corrupt" src="data:image/png;base64,iVBORw0KGgoAAAANSUhEUg=="></body></html>')
    assert image_check(chromium, page, tmp_path) == {'images': 3, 'broken': ['missing', 'corrupt']}


def test_an_empty_page_is_blank(chromium, tmp_path):
    page = tmp_path / 'empty.html'
    page.write_text('<!DOCTYPE html><html><body></body></html>')
    colours, inked = ink(screenshot(chromium, page, tmp_path))
    assert colours < MIN_COLOURS and inked < MIN_INKED_FRACTION, (colours, inked)
