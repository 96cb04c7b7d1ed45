"""A screenshot of an HTML report with headless Chromium (for the README's ``docs/regress-report.png``).

    python -m services.regress.screenshot reports/regress/index.html docs/regress-report.png

Chromium is not a dependency of millsim (``apt-get install -y chromium`` on Debian); the browser runs
with no network features, in a throw-away profile.
"""

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
CHROMIUM = "/usr/bin/chromium"  # Debian's package; the browser tests drive it with Playwright
FLAGS = (  # no network features: without them chromium reaches for the (closed) internet
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-quic",
    "--no-first-run",
    "--hide-scrollbars",
)


def screenshot(html: Path, png: Path, window_size: str = "1400,1800", timeout_s: float = 60.0) -> Path:
    browser = next((b for b in map(shutil.which, BROWSERS) if b), None)
    if browser is None:
        raise SystemExit("screenshot: no chromium on PATH (apt-get install -y chromium)")
    png.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="millsim-chromium-") as profile:
        cmd = [
            browser,
            *FLAGS,
            f"--user-data-dir={profile}",
            f"--screenshot={png.resolve()}",
            f"--window-size={window_size}",
            html.resolve().as_uri(),
        ]
        subprocess.run(cmd, check=True, timeout=timeout_s, capture_output=True)
    if not png.is_file():
        raise SystemExit(f"screenshot: chromium wrote no {png}")
    return png


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("html", type=Path)
    parser.add_argument("png", type=Path)
    parser.add_argument("--window-size", default="1400,1800")
    args = parser.parse_args(argv)
    print(screenshot(args.html, args.png, args.window_size), file=sys.stdout)


if __name__ == "__main__":
    main()
