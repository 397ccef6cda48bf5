"""Open a `hil sim` log with the shipped layout (docs/foxglove-layout.json) in Lichtblick (the
open-source Foxglove Studio) under headless Chromium, and say whether the viewer takes it as is.

Steps: sail the bundled mission in lockstep (`hil sim --duration S`); unpack the Lichtblick web build
into a temporary directory with the log and the layout; serve it on loopback with the build's own
Range-capable server (serve.py); drive headless Chromium with the build's shot.js (puppeteer-core,
installed there by npm); then read what the viewer said: every "Player alert" line of its console
and the text of its Alerts tab, and each panel's text for the viewer's empty-panel messages.
Writes the screenshot (downscaled PNG) and exits 0 only when there is no alert and every panel
shows data.

    apt-get install -y chromium        # once per machine
    .venv/bin/python tests/bench/lichtblick_view.py --lichtblick DIR_OF_THE_LICHTBLICK_BUILD \\
        --out docs/img/lichtblick.png

The Lichtblick build (lichtblick-web.tar.gz, serve.py, shot.js, package.json) is not part of the
project: --lichtblick names the directory that holds it. Map tiles do not load offline (grey).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tarfile
import tempfile
import time
from datetime import UTC
from pathlib import Path
from urllib.parse import quote

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "docs" / "foxglove-layout.json"
# what Lichtblick's panels show instead of data (Map, Plot, Log, Raw Messages)
EMPTY_PANEL_TEXT = ("Waiting for data", "No data", "No topics selected", "No messages",
                    "Unknown topic", "No plottable", "not available")


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def wait_for_port(port: int, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
            return
        except OSError:
            time.sleep(0.2)
    raise RuntimeError(f"the static server did not open port {port}")


def sail(log: Path, duration_s: float) -> None:
    done = subprocess.run([sys.executable, "-m", "hil.cli", "sim", "--duration", repr(duration_s),
                           "--no-plots", "--json", "--log", str(log)], capture_output=True,
                          text=True, cwd=ROOT)
    if done.returncode != 0:
        raise RuntimeError(f"hil sim failed: {done.stderr.strip()[-400:]}")


def seek_time(log: Path) -> str:
    """RFC 3339 time one second before the log's end: the viewer opens there, so the Map shows
    the whole track and the Log panel every event."""
    from datetime import datetime

    from mcap.reader import make_reader

    with open(log, "rb") as stream:
        end_ns = make_reader(stream).get_summary().statistics.message_end_time
    when = datetime.fromtimestamp((end_ns - 1_000_000_000) / 1e9, tz=UTC)
    return when.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def panel_titles(layout: dict) -> list[str]:
    return [config.get("lichtblickPanelTitle", panel_id)
            for panel_id, config in layout["configById"].items()]


def verdict(console_log: str, layout: dict) -> dict:
    """What the viewer complained about, from shot.js's console log."""
    alerts = sorted({line.split("Player alert", 1)[1].strip(" :")
                     for line in console_log.splitlines() if "Player alert" in line})
    body = console_log.split("--- body text ---", 1)[-1].split("--- body text with Alerts", 1)[0]
    alerts_tab = console_log.split("--- body text with Alerts tab open ---", 1)[-1] \
        if "--- body text with Alerts tab open ---" in console_log else ""
    tab_alerts = re.findall(r"Alerts\s*\n?\s*(\d+)", alerts_tab)
    empty = [text for text in EMPTY_PANEL_TEXT if text.lower() in body.lower()]
    missing_titles = [title for title in panel_titles(layout) if title not in body]
    return {"player_alerts": alerts, "alerts_tab_count": tab_alerts, "empty_panel_text": empty,
            "panels_not_shown": missing_titles,
            "ok": not alerts and not empty and not missing_titles
                  and all(n == "0" for n in tab_alerts)}


def shrink(png: Path, out: Path, width: int) -> None:
    from PIL import Image

    with Image.open(png) as image:
        height = round(image.height * width / image.width)
        image.convert("RGB").resize((width, height), Image.LANCZOS).quantize(colors=128).save(
            out, optimize=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lichtblick", type=Path, default=ROOT.parent / "shared" / "lichtblick",
                        help="directory with lichtblick-web.tar.gz, serve.py, shot.js, package.json")
    parser.add_argument("--duration", type=float, default=600.0, help="simulated seconds (600)")
    parser.add_argument("--wait", type=float, default=120.0, help="seconds the viewer gets (120)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "lichtblick.png")
    parser.add_argument("--width", type=int, default=1200, help="width of the written PNG (1200)")
    args = parser.parse_args(argv)
    source = args.lichtblick.resolve()
    layout = json.loads(LAYOUT.read_text())
    with tempfile.TemporaryDirectory(prefix="lichtblick-") as tmp:
        tmp = Path(tmp)
        web, driver = tmp / "web", tmp / "driver"
        web.mkdir()
        driver.mkdir()
        with tarfile.open(source / "lichtblick-web.tar.gz") as archive:
            for member in archive.getmembers():  # --strip-components=1
                parts = Path(member.name).parts[1:]
                if parts:
                    member.name = str(Path(*parts))
                    archive.extract(member, web, filter="data")
        sail(web / "bluelady.mcap", args.duration)
        shutil.copy(LAYOUT, web / "layout.json")
        for name in ("shot.js", "package.json"):
            shutil.copy(source / name, driver / name)
        subprocess.run(["npm", "install", "--silent", "--no-audit", "--no-fund"], cwd=driver,
                       check=True, capture_output=True)
        port = free_port()
        server = subprocess.Popen([sys.executable, str(source / "serve.py"), "--bind", "127.0.0.1",
                                   "--port", str(port), "--dir", str(web)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            wait_for_port(port)
            base = f"http://127.0.0.1:{port}"
            url = (f"{base}/?ds=remote-file&ds.url={quote(base + '/bluelady.mcap', safe='')}"
                   f"&layoutUrl={quote(base + '/layout.json', safe='')}"
                   f"&time={quote(seek_time(web / 'bluelady.mcap'), safe='')}")
            shot = tmp / "shot.png"
            subprocess.run(["node", "shot.js", url, str(shot), repr(args.wait), "console.log"],
                           cwd=driver, check=True, capture_output=True, timeout=args.wait + 180,
                           env=dict(os.environ))
        finally:
            server.terminate()
            server.wait(10)
        console_log = (driver / "console.log").read_text(errors="replace")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        shrink(shot, args.out, args.width)
        alerts_png = tmp / "shot-alerts.png"
        if alerts_png.exists():
            shrink(alerts_png, args.out.with_name(args.out.stem + "-alerts.png"), args.width)
        result = verdict(console_log, layout)
        kept = ROOT / "logs" / "lichtblick-console.log"  # logs/ is never committed
        kept.parent.mkdir(exist_ok=True)
        shutil.copy(driver / "console.log", kept)
    print(json.dumps(result | {"screenshot": str(args.out), "console_log": str(kept)}, indent=1))
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
