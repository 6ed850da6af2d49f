"""Render the README's screenshot of the site (``docs/site.png``) from the committed records.

    python tools/site_screenshot.py [--out docs/site.png]

Builds the site from ``results/`` and ``docs/`` into a temporary folder, opens its leaderboard
page from disk in Debian's headless Chromium (``apt-get install chromium chromium-driver``;
selenium from the ``test`` extra) at a 1560 x 1290 window, and writes the top of the page
scaled to 3/4 with a 128-colour palette (a small PNG that still reads well).  Run it after
``smcbench reproduce`` so that the picture shows the published numbers.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
         "--force-device-scale-factor=1")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "site.png"), help="PNG to write")
    parser.add_argument("--results", default=str(ROOT / "results"), help="records folder")
    args = parser.parse_args(argv)
    from PIL import Image
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    from smcbench.leaderboard import load_records
    from smcbench.site import build_site
    work = Path(tempfile.mkdtemp(prefix="smcbench-shot-"))
    try:
        site = work / "site"
        build_site([rec for _, rec in load_records(Path(args.results))], site, ROOT / "docs")
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for flag in FLAGS + (f"--user-data-dir={work / 'profile'}",):
            options.add_argument(flag)
        driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
        try:
            driver.set_window_size(1560, 1290)
            driver.get((site / "index.html").as_uri())
            raw = work / "raw.png"
            driver.save_screenshot(str(raw))
        finally:
            driver.quit()
        img = Image.open(raw).convert("RGB")
        img = img.resize((img.width * 3 // 4, img.height * 3 // 4), Image.LANCZOS)
        out = Path(args.out)
        tmp = out.with_suffix(".tmp.png")
        img.quantize(colors=128).save(tmp, optimize=True)
        tmp.replace(out)
        print(f"wrote {out} ({out.stat().st_size // 1024} KB, {img.width} x {img.height})")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
