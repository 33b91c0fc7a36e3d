#!/usr/bin/env python3
"""Screenshot an execution trace in Rerun's web viewer, in headless Chromium.

Runs `unbolt execute … --serve` (gRPC and the web viewer on 127.0.0.1), opens the
viewer in headless Chromium through Playwright, waits for it to load and draw, saves
a PNG, and stops the server. The screenshot goes where you say (default
/tmp/unbolt-trace.png), not into the repository.

  pip install playwright            # the Python package; its own browser download is not needed
  apt-get install chromium          # or any Chromium; pass its path with --chromium
  python3 tools/screenshot_trace.py --run-dir data/runs/default [--out FILE.png] [--set KEY=VALUE …]

The run directory must have been through `unbolt demo` (or train … operators). The
viewer renders with SwiftShader (software WebGL), so it needs no GPU.
"""
import argparse
import subprocess
import sys
import time

from playwright.sync_api import sync_playwright


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--unbolt", default="target/release/unbolt", help="the unbolt binary")
    ap.add_argument("--run-dir", default="data/runs/default")
    ap.add_argument("--out", default="/tmp/unbolt-trace.png")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--type", default="APMI", help="static episode type to execute")
    ap.add_argument("--seed", default="7")
    ap.add_argument("--wait-s", type=float, default=45.0, help="how long the viewer gets to load and draw")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a config key for the execution, as unbolt's --set (repeatable)")
    ap.add_argument("--height", type=int, default=1000, help="the viewport's height in pixels")
    args = ap.parse_args()

    server = subprocess.Popen(
        [args.unbolt, "--run-dir", args.run_dir, *(a for kv in args.set for a in ("--set", kv)), "execute", "--type", args.type, "--seed", args.seed, "--serve"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # The server prints "serving: open URL …" once the recording is flushed.
        url = None
        deadline = time.time() + 120
        while url is None and time.time() < deadline:
            line = server.stderr.readline()
            if not line:
                if server.poll() is not None:
                    print(f"unbolt execute --serve exited with {server.returncode}", file=sys.stderr)
                    return 1
                continue
            if line.startswith("serving: open "):
                url = line.split()[2]
        if url is None:
            print("the server did not come up within 120 s", file=sys.stderr)
            return 1
        with sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=args.chromium,
                args=["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"],
            )
            page = browser.new_page(viewport={"width": 1600, "height": args.height})
            page.goto(url)
            page.wait_for_timeout(args.wait_s * 1000)
            page.screenshot(path=args.out)
            browser.close()
        print(f"screenshot of {url} in {args.out}")
        return 0
    finally:
        server.terminate()
        server.wait(timeout=10)


if __name__ == "__main__":
    sys.exit(main())
