"""Another tool's channels beside a run (issue 15): the official Python `mcap` writer copies a
golden recording and adds an `/operator/notes` json channel, which `uwhunt info`, `replay` and
`export` must pass (exit 0, the notes skipped); a filtered copy holding only `/sim/step` must
get `info` (exit 0, the channel listed) and from `replay` a clear exit 2 naming what it lacks.

Usage: check_channels.py UWHUNT_BINARY GOLDEN.mcap WORK_DIR
"""

import json
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import Writer


def copy(src: Path, dst: Path, keep, notes: bool) -> int:
    """Copies `src`'s messages whose topic `keep` accepts, in file order, into `dst`; with
    `notes`, a note at log time 0 before everything and one after every 50th message.
    Returns the number of notes written."""
    written = 0
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        header = reader.get_header()
        w = Writer(out)
        w.start(profile=header.profile, library="check_channels.py (python mcap)")
        notes_id = w.register_channel("/operator/notes", "json", 0)

        def note(t: int) -> None:
            nonlocal written
            body = json.dumps({"note": written, "by": "an operator"}).encode()
            w.add_message(notes_id, log_time=t, data=body, publish_time=t, sequence=written)
            written += 1

        if notes:
            note(0)
        ids = {}
        for i, (schema, channel, message) in enumerate(reader.iter_messages(log_time_order=False)):
            if keep(channel.topic):
                if channel.topic not in ids:
                    sid = w.register_schema(schema.name, schema.encoding, schema.data)
                    ids[channel.topic] = w.register_channel(channel.topic, channel.message_encoding, sid)
                w.add_message(
                    ids[channel.topic],
                    log_time=message.log_time,
                    data=message.data,
                    publish_time=message.publish_time,
                    sequence=message.sequence,
                )
            if notes and i % 50 == 49:
                note(message.log_time)
        w.finish()
    return written


def run(bin_: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([bin_, *args], capture_output=True, text=True)


def expect(done: subprocess.CompletedProcess, code: int, what: str, needle: str = "") -> None:
    out = done.stdout + done.stderr
    if done.returncode != code or needle not in out:
        sys.exit(f"check_channels: {what}: exit {done.returncode} (expected {code}{', saying ' + repr(needle) if needle else ''}):\n{out}")


def main(bin_: str, golden: str, work: str) -> None:
    work_dir = Path(work)
    notes = work_dir / "with-notes.mcap"
    n = copy(Path(golden), notes, lambda t: True, notes=True)
    info = run(bin_, "info", str(notes), "--json")
    expect(info, 0, "info of a copy with notes")
    report = json.loads(info.stdout)
    if not report["uwhunt"] or report["other_channels"] != ["/operator/notes"]:
        sys.exit(f"check_channels: info does not see a uwhunt run with notes beside it: {report}")
    counts = {c["topic"]: c["messages"] for c in report["channels"]}
    if counts.get("/operator/notes") != n:
        sys.exit(f"check_channels: {n} notes written, info counts {counts.get('/operator/notes')}")
    expect(run(bin_, "replay", str(notes)), 0, "replay of a copy with notes", "messages identical")
    expect(
        run(bin_, "export", str(notes), "-o", str(work_dir / "with-notes.rrd")),
        0,
        "export of a copy with notes",
    )
    steps = work_dir / "only-steps.mcap"
    copy(Path(golden), steps, lambda t: t == "/sim/step", notes=False)
    expect(run(bin_, "info", str(steps)), 0, "info of a /sim/step-only copy", "/sim/step")
    expect(run(bin_, "replay", str(steps)), 2, "replay of a /sim/step-only copy", "no /run/start")
    print(f"check_channels: a copy with {n} notes passes info, replay and export; a /sim/step-only copy is described and refused (exit 2)")


if __name__ == "__main__":
    main(*sys.argv[1:])
