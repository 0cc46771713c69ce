"""Headless Debian chromium driven by playwright, the same way for the tests and the bench."""

from __future__ import annotations

from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")
"""Debian's ``chromium`` package (not playwright's own download)."""

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
)
"""Quiet and offline: no sandbox (root in a container), no GPU, no update or sync traffic."""

VIEWPORT = {"width": 1200, "height": 800}


def launch(playwright, profile: Path | str):
    """A persistent browser context on the fresh profile folder ``profile`` (the
    ``--user-data-dir``: playwright refuses that flag in ``args`` and takes it here)."""
    return playwright.chromium.launch_persistent_context(
        str(profile),
        executable_path=str(CHROMIUM),
        headless=True,
        args=list(CHROMIUM_FLAGS),
        viewport=VIEWPORT,
    )
