"""`splatfield view` as a user runs it (a process that prints its address and stops on Ctrl-C) and
`splatfield export-html`."""

from __future__ import annotations

import base64
import re
import signal
import subprocess
import sys
import time
import urllib.request

import pytest

from splatfield.cli import main
from splatfield.example import random_splats
from splatfield.io import ply

pytest.importorskip("viser", reason="the viewer needs viser (pip install splatfield[viewer])")


@pytest.fixture
def scene_file(tmp_path):
    path = tmp_path / "scene.ply"
    ply.write(random_splats(300, 1, seed=2), path)
    return path


def test_view_prints_its_address_serves_the_page_and_stops_on_ctrl_c(scene_file):
    proc = subprocess.Popen([sys.executable, "-m", "splatfield", "view", str(scene_file), "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        url, lines = None, []
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                break
            lines.append(line)
            found = re.search(r"viewer running at (http://127\.0\.0\.1:\d+)", line)
            url = found.group(1) if found else None
        assert url is not None, "".join(lines)
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(2000).lower()
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=30)[0]
    finally:
        proc.kill()
    assert proc.returncode == 0, out
    assert "stopping the viewer" in out and "Traceback" not in out


def test_view_rejects_a_third_scene_and_a_bad_mode(scene_file, capsys):
    assert main(["view", str(scene_file), str(scene_file), str(scene_file)]) == 2
    assert main(["view", str(scene_file), "--mode", "fancy", "--port", "0"]) == 2
    assert "mode" in capsys.readouterr().err


def test_export_html_embeds_the_scene(scene_file, tmp_path, capsys):
    out = tmp_path / "scene.html"
    assert main(["export-html", str(scene_file), str(out)]) == 0
    html = out.read_text()
    data = re.search(r'__VISER_EMBED_DATA__="([^"]+)"', html)
    assert data is not None and len(base64.b64decode(data.group(1))) > 300 * 8  # the splats are in the page
    assert "wrote" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.tmp*"))


def test_export_html_to_a_missing_folder_fails_before_loading(scene_file, tmp_path, capsys):
    assert main(["export-html", str(scene_file), str(tmp_path / "nowhere" / "x.html")]) == 1
    assert "does not exist" in capsys.readouterr().err
