"""Checks a `uwhunt export --format foxglove` file independently of the Rust code: the official
Python `mcap` reader decodes every message (CRCs checked), every message is json and validates
against the schema of its channel, and the `foxglove.*` schemas the file embeds are Foxglove's
published files, pinned in `schemas/foxglove/` (foxglove-sdk tag sdk/v0.26.0).

Usage: check_foxglove.py EXPORT.mcap [--training]
(--training: the export is of a training recording, so /plots/train must be there.)
"""
import json
import sys
from collections import Counter
from pathlib import Path

import jsonschema
from mcap.reader import make_reader

PINNED = Path(__file__).resolve().parent.parent / "schemas" / "foxglove"
FOXGLOVE = {
    "foxglove.FrameTransforms": "FrameTransforms.json",
    "foxglove.SceneUpdate": "SceneUpdate.json",
    "foxglove.Log": "Log.json",
}
TOPICS = {
    "/tf": "foxglove.FrameTransforms",
    "/scene": "foxglove.SceneUpdate",
    "/scene/circles": "foxglove.SceneUpdate",
    "/log": "foxglove.Log",
    "/plots/step": "uwhunt.StepPlot",
    "/plots/episode": "uwhunt.EpisodePlot",
}


def pinned_schema(name: str) -> dict:
    file = FOXGLOVE.get(name, f"{name}.json")
    return json.loads((PINNED / file).read_text(encoding="utf-8"))


def main(path: str, training: bool) -> None:
    validators = {}
    counts = Counter()
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "json", f"{channel.topic}: encoding {channel.message_encoding}"
            assert schema is not None and schema.encoding == "jsonschema", f"{channel.topic}: no jsonschema"
            if schema.name not in validators:
                embedded = json.loads(schema.data)
                pinned = pinned_schema(schema.name)
                assert embedded == pinned, f"{schema.name}: the embedded schema is not the pinned file"
                jsonschema.Draft202012Validator.check_schema(pinned)
                validators[schema.name] = jsonschema.Draft202012Validator(pinned)
            value = json.loads(message.data)
            errors = sorted(validators[schema.name].iter_errors(value), key=lambda e: list(e.path))
            assert not errors, f"{channel.topic} #{counts[channel.topic]}: {errors[0].message} at {list(errors[0].path)}"
            counts[channel.topic] += 1
    want = dict(TOPICS)
    if training:
        want["/plots/train"] = "uwhunt.TrainPlot"
    missing = [t for t in want if counts[t] == 0]
    assert not missing, f"{path}: no messages on {missing}"
    assert all(n in validators for n in FOXGLOVE), f"{path}: not every Foxglove schema used: {sorted(validators)}"
    total = sum(counts.values())
    print(f"ok {path}: {total} json messages on {len(counts)} channels validate against their schemas (Foxglove's pinned ones for {', '.join(sorted(FOXGLOVE))})")


if __name__ == "__main__":
    main(sys.argv[1], "--training" in sys.argv[2:])
