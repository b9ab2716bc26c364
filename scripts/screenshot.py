"""Take a picture of a recording as the Rerun viewer shows it, on a machine with no display.

Starts the real viewer headless (rendered by Mesa's software Vulkan: Debian packages
`mesa-vulkan-drivers libvulkan1`), opens the recording, moves the time cursor to a step,
waits for the layout to settle and saves a PNG of the whole window. The viewer's state
lives in a temporary directory and its analytics are off.

    python scripts/screenshot.py recordings/tutor.rrd --step 2000 --out docs/tutor.png
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SETTLE_S = 4.0  # The viewer lays out and uploads the data over a few frames.
# The headless viewer shows a notice ("Headless viewer running at ...") over the top right
# corner for some seconds after it starts: the picture waits until it is gone.
NOTICE_S = 12.0
LOAD_TIMEOUT_S = 60.0
# The viewer paints a screenshot within 15 s or gives up; a software-rendered 3D view on a
# loaded machine may need more than one try.
SCREENSHOT_TRIES = 4


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("rrd", type=Path)
    parser.add_argument("--out", type=Path, required=True, help="PNG path")
    parser.add_argument("--step", type=int, default=None, help="time cursor on `step`")
    parser.add_argument("--timeline", default="step")
    parser.add_argument("--window-size", default="1600x1000")
    args = parser.parse_args()
    if not args.rrd.is_file():
        print(f"screenshot: error: no such recording: {args.rrd}", file=sys.stderr)
        return 2

    from rerun.experimental import ViewerClient

    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    port = _free_port()
    with tempfile.TemporaryDirectory(prefix="rerun-viewer-") as home:
        env = dict(os.environ)
        for name in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME", "TMPDIR"):
            env[name] = os.path.join(home, name.lower())
            os.makedirs(env[name])
        subprocess.run([rerun, "analytics", "disable"], env=env, capture_output=True)
        viewer = subprocess.Popen(
            [rerun, "--headless", "--bind", "127.0.0.1", "--port", str(port),
             "--window-size", args.window_size, "--hide-welcome-screen"],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True,
        )  # fmt: skip
        started = time.monotonic()
        try:
            client = _connect(ViewerClient, f"rerun+http://127.0.0.1:{port}/proxy", viewer)
            client.open(str(args.rrd.resolve()))
            deadline = time.monotonic() + LOAD_TIMEOUT_S
            while True:
                state = client.get_state()
                loaded = state.recordings and not state.loading
                if loaded and any(t.end is not None for r in state.recordings for t in r.timelines):
                    break
                if time.monotonic() > deadline:
                    raise TimeoutError(f"the viewer did not load {args.rrd}")
                time.sleep(0.5)
            if args.step is not None:
                client.set_time(args.timeline, sequence=args.step, play_state="paused")
            time.sleep(max(SETTLE_S, NOTICE_S - (time.monotonic() - started)))
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_bytes(_screenshot(client))
            for view in client.get_state().views:
                for report in view.reports:
                    print(f"view {view.name!r}: {report.severity}: {report.summary}")
        finally:
            # The `rerun` entry point starts the viewer binary as a child: end the group.
            os.killpg(viewer.pid, signal.SIGTERM)
            viewer.wait(timeout=10)
    print(args.out)
    return 0


def _screenshot(client) -> bytes:
    """The viewer's PNG, asked for up to `SCREENSHOT_TRIES` times."""
    for attempt in range(SCREENSHOT_TRIES):
        try:
            return client.take_screenshot()
        except TimeoutError:
            if attempt == SCREENSHOT_TRIES - 1:
                raise
            time.sleep(SETTLE_S)
    raise AssertionError("unreachable")


def _connect(client_class, url: str, viewer: subprocess.Popen):
    deadline = time.monotonic() + LOAD_TIMEOUT_S
    while True:
        if viewer.poll() is not None:
            raise RuntimeError(f"the viewer exited: {viewer.stderr.read().decode()[-2000:]}")
        try:
            client = client_class.connect(url)
            client.get_state()
            return client
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


if __name__ == "__main__":
    sys.exit(main())
