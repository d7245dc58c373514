"""Checks uwhunt's .rrd exports with the Rerun CLI of the pinned rerun-sdk (independently of the
Rust code): `rerun rrd verify` passes, `rerun rrd print` shows the entity paths the export
promises, and two exports of the same recording compare equal with `rerun rrd compare`.

Usage: check_rrd.py RERUN_BIN UWHUNT_BIN RECORDING.mcap WORKDIR INFO.json
       check_rrd.py --paper RERUN_BIN UWHUNT_BIN PAPER_DIR WORKDIR
       check_rrd.py --diff RERUN_BIN UWHUNT_BIN A.mcap B.mcap WORKDIR same|different
       check_rrd.py --whatif RERUN_BIN UWHUNT_BIN CALM.mcap WORKDIR
(INFO.json is `uwhunt info --json` of the recording: packet entities are required only when
the recording has packets.)
"""
import json
import re
import subprocess
import sys
import zlib
from pathlib import Path

REQUIRED = [
    r"/map/uuv/0", r"/map/target", r"/map/target/r1", r"/map/target/r2",
    r"/map/paths/uuv0/0", r"/map/paths/target/0", r"/plots/belief_age", r"/plots/delta_paper",
    r"/plots/disturbance/uuv0", r"/plots/command/uuv0", r"/plots/payoff/uuv",
    r"/plots/payoff/target", r"/plots/payoff/system", r"/plots/reward", r"/episode/outcome",
    r"/episode/reward", r"/episode/payoff", r"/run/config",
]
WITH_PACKETS = [r"/map/packets/(uuv[0-9]+|target)", r"/plots/delay/(uuv[0-9]+|target)"]
# A training recording's curves (issue 15), and the target's when it learns.
TRAINING = [
    r"/train/reward/hunters", r"/train/capture_rate", r"/train/loss/hunters",
    r"/train/mean_abs_q/hunters", r"/train/epsilon/hunters", r"/train/kappa/cumulative_tau_a",
    r"/train/kappa/cumulative_tau_b", r"/train/kappa/window_tau_a", r"/train/kappa/window_tau_b",
]
TRAINING_TARGET = [
    r"/train/reward/target", r"/train/loss/target", r"/train/mean_abs_q/target",
    r"/train/epsilon/target",
]


def target_learns(mcap_path: str) -> bool:
    """Whether the recording's config has a learning target (its /run/start, read with the
    Python mcap reader and msgpack)."""
    import tomllib

    import msgpack
    from mcap.reader import make_reader

    with open(mcap_path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=["/run/start"]):
            config = tomllib.loads(msgpack.unpackb(message.data)["config_toml"])
            return config["policy"]["target"] == "dqn"
    return False
TIMELINES = ["sim_time", "slot", "episode"]


def run(*args: str) -> str:
    out = subprocess.run(args, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed ({out.returncode}):\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}")
    return out.stdout


def main(rerun: str, uwhunt: str, mcap: str, work: str, info_path: str) -> None:
    with open(info_path, encoding="utf-8") as f:
        info = json.load(f)
    decoded = sum(c["messages"] for c in info["channels"] if c["topic"] == "/acoustic/packet")
    required = REQUIRED + (WITH_PACKETS if decoded else [])
    if info["run"]["training"]:
        required += TRAINING + (TRAINING_TARGET if target_learns(mcap) else [])
    stem = Path(mcap).stem
    a = str(Path(work) / f"{stem}.a.rrd")
    b = str(Path(work) / f"{stem}.b.rrd")
    run(uwhunt, "export", mcap, "-o", a)
    run(uwhunt, "export", mcap, "-o", b)
    run(rerun, "rrd", "verify", a)
    listing = run(rerun, "rrd", "print", a)
    paths = set(re.findall(r" - (/[^ ]+)", listing))
    missing = [p for p in required if not any(re.fullmatch(p, q) for q in paths)]
    assert not missing, f"{a}: missing entity paths {missing}"
    headers = run(rerun, "rrd", "print", "-vv", a)
    # Per chunk of recorded data (the blueprint store has its own timelines): the three
    # timelines are there and log_time is not.
    blocks = re.split(r"(?=Chunk\(chunk_)", headers)
    data_blocks = [blk for blk in blocks if re.match(r"Chunk\(\S+\) with \d+ rows \([^)]*\) - /(map|plots|episode)/", blk)]
    assert data_blocks, f"{a}: no data chunks in the listing"
    for blk in data_blocks:
        assert "log_time" not in blk, f"{a}: log_time should be off: {blk[:200]}"
    # A marker's size, colour and label are static (logged once, issue 30); its positions are
    # the chunks on the timelines.
    steps = [blk for blk in data_blocks if " - /map/uuv/0 " in blk and "Points2D:positions" in blk]
    assert steps, f"{a}: no /map/uuv/0 chunk of positions"
    marker = [blk for blk in data_blocks if " - /map/uuv/0 " in blk and "Points2D:labels" in blk]
    assert marker, f"{a}: /map/uuv/0 has no label"
    for t in TIMELINES:
        assert re.search(rf"\b{t}\b", steps[0]), f"{a}: no timeline {t}"
    # Paths are revealed slot by slot (issue 15): a path segment has a row per slot, never one
    # whole path logged ahead of time.
    path_blocks = [blk for blk in data_blocks if " - /map/paths/uuv0/0 " in blk]
    assert path_blocks, f"{a}: no /map/paths/uuv0/0 chunk"
    rows = [int(re.match(r"Chunk\(\S+\) with (\d+) rows", blk).group(1)) for blk in path_blocks]
    assert max(rows) > 1, f"{a}: /map/paths/uuv0/0 has one row per chunk: a path logged at once"
    # The recording is named (after its source file) for the viewer's list.
    assert "RecordingInfo:name" in headers, f"{a}: the recording has no name"
    run(rerun, "rrd", "compare", a, b)
    print(f"ok {mcap}: rrd verified, {len(paths)} entity paths, two exports compare equal")


def paper(rerun: str, uwhunt: str, directory: str, work: str) -> None:
    """The .rrd of a paper directory: verified, every cell's four curves and its paths, and two
    exports compare equal."""
    plan = json.loads((Path(directory) / "plan.json").read_text())
    # Every unit's manifest checked independently: each file's size and CRC-32 (zlib's).
    for u in plan["units"]:
        unit = Path(directory) / "units" / u["name"]
        manifest = json.loads((unit / "unit.json").read_text())
        assert manifest["unit_digest"] == u["unit_digest"], f"{unit}: not the plan's unit"
        for f in manifest["files"]:
            data = (unit / f["name"]).read_bytes()
            assert len(data) == f["bytes"], f"{unit / f['name']}: {len(data)} bytes, manifest {f['bytes']}"
            assert f"{zlib.crc32(data):08x}" == f["crc32"], f"{unit / f['name']}: CRC-32 differs"
    cells = sorted(u["name"] for u in plan["units"] if u["kind"] == "run")
    assert cells, f"{directory}: no cells"
    for c in cells:
        assert (Path(directory) / "units" / c / f"{c}.train.mcap").is_file(), f"{directory}: no recording of {c}"
    a = str(Path(work) / "paper.a.rrd")
    b = str(Path(work) / "paper.b.rrd")
    run(uwhunt, "export", directory, "-o", a)
    run(uwhunt, "export", directory, "-o", b)
    run(rerun, "rrd", "verify", a)
    listing = run(rerun, "rrd", "print", a)
    paths = set(re.findall(r" - (/[^ ]+)", listing))
    # A learning target (paper --target dqn): report.json's runs have the pursuit team against
    # each trained target, and the .rrd has the target's reward curve of every run.
    report = json.loads((Path(directory) / "report.json").read_text())
    learns = any("pursuit_vs_target" in r for r in report["runs"])
    curves = ("reward", "kappa", "kappa_window", "capture_rate") + (("target_reward",) if learns else ())
    for c in cells:
        delay, cell = c.split("-", 1)
        for what in curves:
            assert f"/fig3/{what}/{delay}/{cell}" in paths, f"{a}: no /fig3/{what}/{delay}/{cell}"
        assert f"/fig3/paths/{delay}/{cell}/target" in paths, f"{a}: no paths of {c}"
        base = re.sub(r"-s[0-9]+$", "", cell)
        for what in ("reward", "kappa") + (("capture_rate", "target_reward") if learns else ()):
            for band in ("mean", "min", "max"):
                assert f"/fig3/{what}/{delay}/{base}/{band}" in paths, f"{a}: no /fig3/{what}/{delay}/{base}/{band}"
    run(rerun, "rrd", "compare", a, b)
    print(f"ok {directory}: {len(plan['units'])} unit manifests (sizes, zlib CRC-32) hold; paper rrd verified, {len(cells)} cells{' (with a learning target)' if learns else ''}, two exports compare equal")




def divergence_rows(rerun: str, rrd: str) -> dict:
    """Every /divergence/* entity's rows of an .rrd as (slot, values or text), read from
    `rerun rrd print -vvv` (a long cell ends cut short, with an ellipsis)."""
    listing = run(rerun, "rrd", "print", "-vvv", rrd)
    rows = {}
    for blk in re.split(r"(?=Chunk\(chunk_)", listing):
        head = re.match(r"Chunk\(\S+\) with \d+ rows \([^)]*\) - (/divergence/\S+) ", blk)
        if not head:
            continue
        entity = head.group(1)
        for line in blk.splitlines():
            if "│ │ row_" not in line:
                continue
            cells = [c.strip() for c in line.split("┆")]
            if len(cells) < 3 or not cells[2].isdigit():
                continue  # a static row (names, colours)
            slot = int(cells[2])
            value = cells[-1].rstrip("│ ").strip()
            rows.setdefault(entity, []).append((slot, value))
    return rows


def diff_check(rerun: str, uwhunt: str, a: str, b: str, work: str, same: bool) -> None:
    """`uwhunt diff A B --rrd`: verified, two exports compare equal; a recording with itself
    has every gap exactly zero and no divergence mark; different runs are marked where the
    JSON says they part."""
    out_a = str(Path(work) / "diff.a.rrd")
    out_b = str(Path(work) / "diff.b.rrd")
    done = subprocess.run([uwhunt, "diff", a, b, "--json", "--rrd", out_a], capture_output=True, text=True)
    assert done.returncode == (0 if same else 1), done.stderr
    report = json.loads(done.stdout)
    subprocess.run([uwhunt, "diff", a, b, "--rrd", out_b], capture_output=True, check=False)
    run(rerun, "rrd", "verify", out_a)
    run(rerun, "rrd", "compare", out_a, out_b)
    rows = divergence_rows(rerun, out_a)
    aligned = sum(e["aligned_slots"] for e in report["divergence"])
    # Position and heading also have a row at each episode's start: the spawns' gap.
    spawned = sum(1 for e in report["divergence"] if e["aligned_slots"] > 0)
    gaps = ["/divergence/position_gap_m", "/divergence/heading_gap_rad", "/divergence/belief_age_gap_s",
            "/divergence/payoff_gap", "/divergence/reward_gap"]
    for g in gaps:
        want = aligned + (spawned if g in gaps[:2] else 0)
        assert len(rows.get(g, [])) == want, f"{out_a}: {g} has {len(rows.get(g, []))} rows, not {want} ({aligned} slots aligned)"
    links = {e: r for e, r in rows.items() if e.startswith("/divergence/packet_delay_gap_s/")}
    assert links, f"{out_a}: no packet-delay link has a row"
    for e, r in links.items():
        assert 0 < len(r) <= aligned, f"{out_a}: {e} has {len(r)} rows, {aligned} slots aligned"
    link_values = [values_of(v) for r in links.values() for _, v in r]
    if same:
        for g in gaps:
            for slot, value in rows[g]:
                assert "…" not in value, f"{out_a}: {g} at slot {slot} is cut short: {value}"
                assert all(v == 0.0 for v in values_of(value)), f"{out_a}: {g} at slot {slot}: {value}"
        assert all(v == 0.0 for vs in link_values for v in vs), f"{out_a}: a packet-delay gap is not 0"
        assert "/divergence/first" not in rows, f"{out_a}: a divergence marked in a run against itself"
    else:
        marks = sorted(rows.get("/divergence/first", []))
        want = [e for e in report["divergence"] if e["first_divergent_slot"] is not None]
        assert len(marks) == len(want), f"{out_a}: {len(marks)} marks, {len(want)} divergent episodes"
        # Each mark at its episode's first divergent slot: an episode's outcomes sit at its
        # last slot, and the next episode starts one slot later.
        ends = [slot for slot, _ in sorted(rows["/divergence/outcomes"])]
        bases = [0] + [end + 1 for end in ends[:-1]]
        for (slot, text), e in zip(marks, want):
            at = bases[e["episode"]] + e["first_divergent_slot"] + 1
            assert slot == at, f"{out_a}: episode {e['episode']} marked at slot {slot}, not {at}: {text}"
            assert f"diverges at slot {e['first_divergent_slot']} ({e['first_field']}" in text, f"{out_a}: {text}"
        assert any(v != 0.0 for vs in link_values for v in vs), f"{out_a}: every packet-delay gap is 0"
    print(f"ok diff {a} {b}: rrd verified, {aligned} aligned slots of gaps on {len(links)} packet links, two exports compare equal")


def values_of(cell: str) -> list:
    """A printed Scalars cell (`[0.1, 0.2]`) as floats; a cell cut short (`…`) gives the values
    before the cut."""
    out = []
    for x in cell.strip().strip("[]").split(","):
        x = x.strip()
        if not x or x.endswith("…"):
            break
        out.append(float(x))
    return out


def whatif_check(rerun: str, uwhunt: str, calm: str, work: str) -> None:
    """`uwhunt replay CALM --keep-going --set disturbance.tau_max_n=20 --rrd`: on a recording
    made with 0 N, the JSON names each episode's first divergent slot and field; the .rrd
    verifies, and in each episode its position gaps start at exactly 0 (the spawns' row: the
    same seed spawns the same), are below 1 m after the first slot, and grow."""
    out = str(Path(work) / "whatif.rrd")
    done = subprocess.run([uwhunt, "replay", calm, "--keep-going", "--set", "disturbance.tau_max_n=20",
                           "--rrd", out, "--json"], capture_output=True, text=True)
    assert done.returncode == 1, f"exit {done.returncode}: {done.stderr}"
    report = json.loads(done.stdout)
    for e in report["episodes"]:
        assert e["first_divergent_slot"] is not None and e["first_field"], f"episode {e['episode']}: {e}"
    run(rerun, "rrd", "verify", out)
    rows = divergence_rows(rerun, out)["/divergence/position_gap_m"]
    # Episodes on the slot timeline: a gap of at least one slot between them.
    episodes, last = [], None
    for slot, value in sorted(rows):
        if last is None or slot > last + 1:
            episodes.append([])
        episodes[-1].append(max(values_of(value)))
        last = slot
    assert len(episodes) == len(report["episodes"]), f"{out}: {len(episodes)} episodes of rows"
    for k, gaps in enumerate(episodes):
        assert gaps[0] == 0.0, f"{out}: episode {k} starts {gaps[0]} m apart"
        assert 0.0 < gaps[1] < 1.0, f"{out}: episode {k} is {gaps[1]} m apart after its first slot"
        assert max(gaps) > gaps[1], f"{out}: episode {k}'s gap does not grow: {gaps[:5]}"
    print(f"ok what-if {calm}: {len(episodes)} episodes part at slot "
          f"{[e['first_divergent_slot'] for e in report['episodes']]}, start 0 m apart and drift to "
          f"{[round(max(g), 3) for g in episodes]} m; rrd verified")


def sweep_check(rerun: str, uwhunt: str, sweep_dir: str, work: str) -> None:
    """A sweep's sweep.rrd (issue 24): it verifies, holds the dose-response series of every
    treatment that has a capture rate (mean, min and max over seeds), and a second report of the
    same directory writes a file that compares equal."""
    rrd = Path(sweep_dir) / "sweep.rrd"
    run(rerun, "rrd", "verify", str(rrd))
    listing = run(rerun, "rrd", "print", str(rrd))
    paths = set(re.findall(r" - (/[^ ]+)", listing))
    report = json.loads((Path(sweep_dir) / "report.json").read_text())
    teams = sorted({c["treatment"] for c in report["cells"] if c["response"] == "capture_rate"})
    assert teams, f"{sweep_dir}: no capture-rate cells"
    for t in teams:
        for part in ("mean", "min", "max"):
            assert any(re.fullmatch(rf"/dose/[^/]+/capture_rate/{re.escape(t)}/{part}", p) for p in paths), \
                f"{rrd}: no /dose/*/capture_rate/{t}/{part} among {sorted(paths)[:20]}"
    first = Path(work) / "sweep.first.rrd"
    first.write_bytes(rrd.read_bytes())
    run(uwhunt, "sweep", "report", "--out", sweep_dir)
    run(rerun, "rrd", "compare", str(first), str(rrd))
    print(f"ok sweep {sweep_dir}: sweep.rrd verified, the dose-response series of {teams}, two reports compare equal")


if __name__ == "__main__":
    if sys.argv[1] == "--sweep":
        # --sweep RERUN UWHUNT SWEEP_DIR WORK
        sweep_check(*sys.argv[2:6])
    elif sys.argv[1] == "--paper":
        paper(*sys.argv[2:6])
    elif sys.argv[1] == "--whatif":
        # --whatif RERUN UWHUNT CALM.mcap WORK
        whatif_check(*sys.argv[2:6])
    elif sys.argv[1] == "--diff":
        # --diff RERUN UWHUNT A B WORK same|different
        diff_check(*sys.argv[2:7], sys.argv[7] == "same")
    else:
        main(*sys.argv[1:6])
