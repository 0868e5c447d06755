"""Bytes per second the viewer sends a browser while it plays, by kind of message.

    python tools/viewer_traffic.py [RUN] [--seconds 10] [--speeds 1 16]

Serves a run folder (without RUN: a fresh 60 s run), opens it in headless chromium
(Playwright, Debian's /usr/bin/chromium), starts playback at each speed and counts the
websocket bytes the page receives over `--seconds` of wall time, and how many of them each
kind of viser message carries (decoded with msgpack, as viser sends them).
"""

from __future__ import annotations

import argparse
import collections
import tempfile
from pathlib import Path

import msgpack
import zstandard

from emorl.experiments.config import RunConfig, replace
from emorl.experiments.run import run
from emorl.viewer.app import serve

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-background-networking", "--disable-gpu"]
SETTLE_SECONDS = 5.0
"""Wall seconds for the page to load the scene before counting starts."""


def _binary_indices(value) -> list[int]:
    """The binary buffers a message refers to (viser's `__binary_index` placeholders)."""
    if isinstance(value, dict):
        if "__binary_index" in value:
            return [value["__binary_index"]]
        return [i for v in value.values() for i in _binary_indices(v)]
    if isinstance(value, list):
        return [i for v in value for i in _binary_indices(v)]
    return []


def kinds(payload: bytes | str) -> collections.Counter:
    """Bytes of one websocket frame by viser message type. viser's frame: two 8-byte sizes,
    zstd-compressed msgpack of the messages, then their numpy arrays raw; the compressed
    part is shared out by each message's msgpack size, each array to its message."""
    if isinstance(payload, str):
        return collections.Counter({"text": len(payload)})
    compressed = int.from_bytes(payload[8:16], "little")
    inner = msgpack.unpackb(
        zstandard.ZstdDecompressor().decompress(payload[16 : 16 + compressed]),
        raw=False, strict_map_key=False,
    )  # fmt: skip
    lengths = inner.get("binaryBufferLengths", [])
    out: collections.Counter = collections.Counter()
    sizes = [len(msgpack.packb(m)) for m in inner["messages"]]
    for message, size in zip(inner["messages"], sizes, strict=True):
        name = message.get("type", "?")
        if name == "GuiUpdateMessage":
            name += ": " + ",".join(sorted(message.get("updates", {})))
        out[name] += (16 + compressed) * size / max(1, sum(sizes))
        out[name] += sum(lengths[i] for i in _binary_indices(message))
    return out


def measure(folder: Path, speeds: list[float], seconds: float) -> None:
    from playwright.sync_api import sync_playwright

    served = serve(folder, port=0)
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1600, "height": 1000})
            counts: collections.Counter = collections.Counter()
            page.on(
                "websocket", lambda ws: ws.on("framereceived", lambda p: counts.update(kinds(p)))
            )
            page.goto(served.url)
            app = served.view(timeout=60.0)  # the page's own view
            page.wait_for_timeout(SETTLE_SECONDS * 1e3)  # events arrive while it waits
            for speed in speeds:
                app.set_frame(0)
                app.set_speed(speed)
                page.wait_for_timeout(1e3)
                counts.clear()
                app.play(True)
                page.wait_for_timeout(seconds * 1e3)
                app.play(False)
                total = sum(counts.values())
                print(f"{speed:g}x: {total / seconds / 1e3:.1f} kB/s over {seconds:g} s")
                for name, size in counts.most_common(6):
                    print(f"    {name:50s} {size / seconds / 1e3:7.1f} kB/s")
            counts.clear()
            page.wait_for_timeout(seconds * 1e3)
            print(f"paused: {sum(counts.values()) / seconds / 1e3:.2f} kB/s")
            browser.close()
    finally:
        served.close()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", nargs="?", type=Path)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--speeds", type=float, nargs="*", default=[1.0, 16.0])
    args = parser.parse_args(argv)
    if args.run is not None:
        measure(args.run, args.speeds, args.seconds)
        return
    with tempfile.TemporaryDirectory() as tmp:
        config = replace(RunConfig(), {"quick": True, "out": f"{tmp}/run", "progress": False,
                                       "figures": False})  # fmt: skip
        measure(run(config), args.speeds, args.seconds)


if __name__ == "__main__":
    main()
