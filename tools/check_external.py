"""Reads one uwhunt recording with the official Python mcap reader, independently of the Rust
code, and checks it against `uwhunt info --json`.

Checks: the file reads end to end (summary and messages); every message decodes as msgpack and
validates against the JSON Schema embedded in the file for its channel; the first message is
/run/start from uwhunt; every chunk CRC and the data section CRC are right; per-channel message counts equal those of `uwhunt info --json` and of
the file's statistics record; log times never decrease.
"""
import json
import sys
from collections import Counter

import jsonschema
import msgpack
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader


def main(path: str, info_path: str) -> None:
    with open(info_path, encoding="utf-8") as f:
        info = json.load(f)
    counts = Counter()
    validators = {}
    last_time = -1
    first_topic = None
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None, f"{path}: no summary section"
        header = reader.get_header()
        assert header.profile == "uwhunt", header.profile
        assert header.library.startswith("uwhunt "), header.library
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if first_topic is None:
                first_topic = channel.topic
            assert schema.encoding == "jsonschema", schema.encoding
            assert channel.message_encoding == "msgpack", channel.message_encoding
            if schema.id not in validators:
                validators[schema.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
            value = msgpack.unpackb(message.data, raw=False, strict_map_key=True)
            errors = sorted(validators[schema.id].iter_errors(value), key=str)
            assert not errors, f"{path}: {channel.topic} seq {message.sequence}: {errors[0].message}"
            if channel.topic == "/run/start":
                assert value["program"] == "uwhunt"
            assert message.log_time >= last_time, f"{path}: log time went back on {channel.topic}"
            assert message.publish_time == message.log_time
            last_time = message.log_time
            counts[channel.topic] += 1
        stats = summary.statistics
        stat_counts = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items() if n}
    assert first_topic == "/run/start", first_topic
    # A second, linear pass that checks every chunk CRC and the data section CRC.
    with open(path, "rb") as f:
        linear = sum(1 for r in StreamReader(f, validate_crcs=True).records if type(r).__name__ == "Message")
    assert linear == sum(counts.values()), f"{path}: linear pass read {linear} messages"
    ours = {c["topic"]: c["messages"] for c in info["channels"]}
    assert dict(counts) == ours, f"{path}: python {dict(counts)} != uwhunt info {ours}"
    assert dict(counts) == stat_counts, f"{path}: python {dict(counts)} != statistics {stat_counts}"
    assert info["messages_intact"] == sum(counts.values())
    assert info["uwhunt"] is True and info["intact"] is True
    print(f"ok {path}: {sum(counts.values())} messages on {len(counts)} channels, all valid")


def model(path: str) -> None:
    """A model file: a msgpack map with the magic, a 16-hex-digit hash and a network whose
    layer shapes chain from the observation to the 15 actions, every weight finite."""
    import math
    with open(path, "rb") as f:
        m = msgpack.unpackb(f.read(), raw=False)
    assert m["magic"] == "uwhunt-model", m.get("magic")
    assert len(m["hash"]) == 16 and int(m["hash"], 16) >= 0
    obs = {"delay_aware": 7, "baseline": 4}[m["model"]["observation"]]
    # The hunters' network and, when the target learned (policy.target = "dqn"), the target's:
    # the same shapes (each node observes M others).
    nets = [m["model"]["net"]["layers"]]
    if "target_net" in m["model"]:
        nets.append(m["model"]["target_net"]["layers"])
    for net in nets:
        assert net[0]["inputs"] == 4 + obs * m["model"]["num_uuvs"], net[0]["inputs"]
        for a, b in zip(net, net[1:]):
            assert a["outputs"] == b["inputs"]
        assert net[-1]["outputs"] == 15
        for layer in net:
            assert len(layer["w"]) == layer["inputs"] * layer["outputs"] and len(layer["b"]) == layer["outputs"]
            assert all(math.isfinite(v) for v in layer["w"] + layer["b"])
    net = nets[0]
    print(f"ok {path}: model {m['hash']}, layers {[l['inputs'] for l in net] + [15]}"
          f"{', and a target network' if len(nets) > 1 else ''}")


if __name__ == "__main__":
    if sys.argv[1] == "--model":
        model(sys.argv[2])
    else:
        main(sys.argv[1], sys.argv[2])
