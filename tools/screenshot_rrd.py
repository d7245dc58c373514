"""Opens a Rerun web-viewer URL in headless Debian chromium and saves a screenshot.

Usage: screenshot_rrd.py URL OUT.png WAIT_SECONDS [TIME]

With TIME, the time cursor is put there first: the time panel's time box (bottom left of the
1600x900 page in Rerun 0.36.3's layout) is clicked, TIME typed into it (uwhunt's blueprints open paused, so it stays there).
"""
import sys
import time

from playwright.sync_api import sync_playwright


# Where Rerun 0.36.3's web viewer puts the time panel's time box on a 1600x900 page.
TIME_BOX = (312, 765)


def main(url: str, out: str, wait_s: str, at_time: str = "") -> None:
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
        if at_time:
            page.mouse.click(*TIME_BOX)
            time.sleep(1)
            page.keyboard.press("Control+A")
            page.keyboard.type(at_time)
            page.keyboard.press("Enter")
            time.sleep(2)
        page.screenshot(path=out)
        browser.close()


if __name__ == "__main__":
    main(*sys.argv[1:5])
