"""Opens a Rerun web-viewer URL in headless Debian chromium and saves a screenshot.

Usage: screenshot_rrd.py URL OUT.png WAIT_SECONDS
"""
import sys
import time

from playwright.sync_api import sync_playwright


def main(url: str, out: str, wait_s: str) -> None:
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path="/usr/bin/chromium",
            headless=True,
            args=[
                "--no-sandbox",
                "--disable-gpu-sandbox",
                "--use-gl=angle",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
                "--disable-quic",
            ],
        )
        page = browser.new_page(viewport={"width": 1600, "height": 900})
        page.goto(url)
        time.sleep(float(wait_s))
        page.screenshot(path=out)
        browser.close()


if __name__ == "__main__":
    main(*sys.argv[1:4])
