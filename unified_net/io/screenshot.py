"""Screenshot of the rerun viewer without a display: an .rrd in, a PNG of the whole viewer
(default blueprint) out, at a chosen frame.

    python -m unified_net.io.screenshot runs/demo/sample_match.rrd shot.png [--frame 40]

Needs a Vulkan driver for the headless viewer (Debian: `mesa-vulkan-drivers libvulkan1`).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path


def screenshot(rrd: Path, png: Path, frame: int | None = None, settle_s: float = 5.0) -> None:
    from rerun.experimental import ViewerClient

    # The viewer binary ships in the rerun-sdk wheel, beside this interpreter (not always on PATH).
    binary = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    client = ViewerClient.spawn(headless=True, hide_welcome_screen=True, executable_path=binary)
    try:
        client.open(str(Path(rrd).resolve()))
        if frame is not None:
            client.set_time("frame", sequence=frame, play_state="paused")
        time.sleep(settle_s)  # the views fill in over a few repaints after the load
        client.save_screenshot(str(Path(png).resolve()))
    finally:
        client.quit()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m unified_net.io.screenshot", description=__doc__.splitlines()[0])
    p.add_argument("rrd", type=Path, help="the recording")
    p.add_argument("png", type=Path, help="the screenshot to write")
    p.add_argument("--frame", type=int, default=None, help="frame to show (default: where the viewer opens)")
    args = p.parse_args(argv)
    screenshot(args.rrd, args.png, args.frame)
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
