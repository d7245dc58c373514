//! Every message written validates against its channel's JSON Schema (the file in `schemas/`,
//! which is also the one embedded in the recording). A small validator covers the keywords the
//! schemas use: type, const, enum, properties, required, additionalProperties, items,
//! minItems, maxItems, minimum, maximum.

use rmpv::Value;
use serde_json::Value as J;

use uwhunt::msg::{CHANNELS, SCHEMAS};

fn type_ok(t: &str, v: &Value) -> bool {
    match t {
        "object" => v.is_map(),
        "array" => v.is_array(),
        "string" => v.is_str(),
        "boolean" => v.is_bool(),
        "null" => v.is_nil(),
        "integer" => v.is_u64() || v.is_i64(),
        "number" => v.is_u64() || v.is_i64() || v.is_f64() || v.is_f32(),
        _ => false,
    }
}

fn as_f64(v: &Value) -> Option<f64> {
    v.as_f64()
        .or_else(|| v.as_u64().map(|x| x as f64))
        .or_else(|| v.as_i64().map(|x| x as f64))
}

fn to_json(v: &Value) -> J {
    match v {
        Value::Nil => J::Null,
        Value::Boolean(b) => J::Bool(*b),
        Value::String(s) => J::String(s.as_str().unwrap_or("").to_string()),
        _ => as_f64(v).map(J::from).unwrap_or(J::Null),
    }
}

fn validate(schema: &J, v: &Value, path: &str) -> Result<(), String> {
    let err = |m: String| Err(format!("{path}: {m}"));
    if let Some(t) = schema.get("type") {
        let ok = match t {
            J::String(s) => type_ok(s, v),
            J::Array(a) => a.iter().any(|s| type_ok(s.as_str().unwrap(), v)),
            _ => false,
        };
        if !ok {
            return err(format!("{v} is not of type {t}"));
        }
    }
    if let Some(c) = schema.get("const")
        && &to_json(v) != c
    {
        return err(format!("{v} != const {c}"));
    }
    if let Some(J::Array(options)) = schema.get("enum")
        && !options.contains(&to_json(v))
    {
        return err(format!("{v} not in enum"));
    }
    if let Some(min) = schema.get("minimum").and_then(J::as_f64)
        && as_f64(v).is_some_and(|x| x < min)
    {
        return err(format!("{v} < minimum {min}"));
    }
    if let Some(max) = schema.get("maximum").and_then(J::as_f64)
        && as_f64(v).is_some_and(|x| x > max)
    {
        return err(format!("{v} > maximum {max}"));
    }
    if let Value::Map(entries) = v {
        let props = schema.get("properties").and_then(J::as_object);
        for (k, val) in entries {
            let key = k
                .as_str()
                .ok_or_else(|| format!("{path}: non-string key"))?;
            match props.and_then(|p| p.get(key)) {
                Some(s) => validate(s, val, &format!("{path}.{key}"))?,
                None if schema.get("additionalProperties") == Some(&J::Bool(false)) => {
                    return err(format!("unexpected property {key}"));
                }
                None => {}
            }
        }
        if let Some(J::Array(req)) = schema.get("required") {
            for r in req {
                let r = r.as_str().unwrap();
                if !entries.iter().any(|(k, _)| k.as_str() == Some(r)) {
                    return err(format!("missing required property {r}"));
                }
            }
        }
    }
    if let Value::Array(items) = v {
        if let Some(min) = schema.get("minItems").and_then(J::as_u64)
            && (items.len() as u64) < min
        {
            return err(format!("fewer than {min} items"));
        }
        if let Some(max) = schema.get("maxItems").and_then(J::as_u64)
            && (items.len() as u64) > max
        {
            return err(format!("more than {max} items"));
        }
        if let Some(s) = schema.get("items") {
            for (i, it) in items.iter().enumerate() {
                validate(s, it, &format!("{path}[{i}]"))?;
            }
        }
    }
    Ok(())
}

#[test]
fn schemas_on_disk_are_the_embedded_ones() {
    for (spec, embedded) in CHANNELS.iter().zip(SCHEMAS) {
        let on_disk =
            std::fs::read_to_string(crate::repo().join("schemas").join(spec.file)).unwrap();
        assert_eq!(&on_disk, embedded, "{}", spec.file);
        let j: J = serde_json::from_str(embedded).unwrap();
        assert_eq!(j["title"], spec.schema);
    }
}

#[test]
fn every_message_validates_against_its_schema() {
    let schemas: Vec<J> = SCHEMAS
        .iter()
        .map(|s| serde_json::from_str(s).unwrap())
        .collect();
    let runs = [
        crate::config(&[
            "run.episodes=2",
            "disturbance.tau_max_n=10",
            "disturbance.current=true",
        ]),
        // Losses of every kind, collisions between UUVs (pure pursuit), a random target.
        crate::config(&[
            "run.episodes=2",
            "acoustics.mac=aloha",
            "scenario.num_uuvs=6",
            "acoustics.drop_probability=0.2",
            "policy.pursuit_separation_m=0",
            "policy.target=random",
        ]),
        crate::config(&[
            "run.episodes=1",
            "delay.model=none",
            "scenario.max_slots=10",
        ]),
        crate::config(&[
            "run.episodes=1",
            "policy.hunters=game",
            "policy.target=game",
            "scenario.max_slots=10",
        ]),
    ];
    let mut counts = vec![0usize; CHANNELS.len()];
    let mut files: Vec<Vec<u8>> = runs
        .iter()
        .enumerate()
        .map(|(r, cfg)| crate::record(cfg, r == 2))
        .collect();
    // A training recording (with /train/episode) and a run of its model (the model embedded
    // in /run/start).
    let dir = crate::scratch("schema-train");
    let train_cfg = uwhunt::learn::train::training_config(&crate::config(&[
        "dqn.episodes=3",
        "dqn.batch=8",
        "dqn.memory=32",
        "dqn.hidden=[8]",
        "dqn.record_every=2",
        "scenario.max_slots=20",
    ]));
    let paths = uwhunt::record::train::TrainPaths::beside(&dir.join("m.uwm"));
    let (_, model) = uwhunt::record::train::train_to_files(
        uwhunt::record::train::Start::Fresh {
            cfg: train_cfg.clone(),
            record_all_slots: false,
        },
        &paths,
        |_| {},
    )
    .unwrap();
    files.push(std::fs::read(&paths.recording).unwrap());
    let mut run_cfg = train_cfg;
    run_cfg.run.episodes = 1;
    let sim = uwhunt::policies::World::new(&run_cfg, Some(std::sync::Arc::new(model))).unwrap();
    files.push(
        uwhunt::record::record_sim_to_vec(&sim, false, |_| {})
            .unwrap()
            .0,
    );
    for (r, bytes) in files.iter().enumerate() {
        let (_, msgs) = uwhunt::record::read_messages(bytes).unwrap();
        let mut last_t = 0;
        for (i, m) in msgs.iter().enumerate() {
            assert!(
                m.log_time_ns >= last_t,
                "run {r} message {i}: log time went back"
            );
            last_t = m.log_time_ns;
            let v = rmpv::decode::read_value(&mut &m.data[..]).unwrap();
            let ch = m.channel as usize;
            counts[ch] += 1;
            validate(&schemas[ch], &v, m.channel.spec().topic)
                .unwrap_or_else(|e| panic!("run {r} message {i}: {e}"));
        }
    }
    assert!(
        counts.iter().all(|&c| c > 0),
        "every channel was exercised: {counts:?}"
    );
}

#[test]
fn the_validator_rejects_what_it_should() {
    let schema: J = serde_json::from_str(SCHEMAS[6]).unwrap();
    let bad = Value::Map(vec![(Value::from("episodes"), Value::from("three"))]);
    assert!(validate(&schema, &bad, "/run/end").is_err());
}

/// Recordings with every channel in them: an acoustic run with losses, disturbances, the
/// current and sub-steps; game policies (`/game/decision`); a training run with a learning
/// target (`/train/episode` with its target); a run of the trained model (`/run/start` with
/// the model and the target's network).
fn recordings_of_every_channel() -> Vec<Vec<u8>> {
    use uwhunt::record::train::{Start, TrainPaths, train_to_files};
    let acoustic = crate::config(&[
        "run.episodes=2",
        "acoustics.mac=aloha",
        "scenario.num_uuvs=6",
        "acoustics.drop_probability=0.2",
        "policy.pursuit_separation_m=0",
        "disturbance.tau_max_n=10",
        "disturbance.current=true",
    ]);
    let game = crate::config(&[
        "run.episodes=1",
        "policy.hunters=game",
        "policy.target=game",
        "scenario.max_slots=40",
    ]);
    let mut sets = crate::SMALL_NET_SETS.to_vec();
    sets.extend([
        "dqn.episodes=6",
        "policy.target=dqn",
        "scenario.max_slots=30",
    ]);
    let training = uwhunt::learn::train::training_config(&crate::config(&sets));
    let dir = crate::scratch("wire-every-channel");
    let paths = TrainPaths::beside(&dir.join("t.uwm"));
    let start = Start::Fresh {
        cfg: training.clone(),
        record_all_slots: true,
    };
    let (_, model) = train_to_files(start, &paths, |_| {}).expect("training succeeds");
    let mut with_model = training;
    with_model.run.episodes = 2;
    let world = uwhunt::policies::World::new(&with_model, Some(std::sync::Arc::new(model)))
        .expect("the model fits its config");
    vec![
        crate::record(&acoustic, true),
        crate::record(&game, false),
        std::fs::read(&paths.recording).expect("the training recording"),
        uwhunt::record::record_sim_to_vec(&world, false, |_| {})
            .expect("recording succeeds")
            .0,
    ]
}

/// Every message of every channel, decoded and encoded again by its `message!` declaration's
/// `Wire` encoding, gives the recorded bytes, and so does rmp-serde's named map: the
/// declaration is the only encoder, and it agrees with serde.
#[test]
fn the_wire_encoding_writes_the_bytes_rmp_serde_writes_on_every_channel() {
    use uwhunt::msg::{ALL_CHANNELS, Message};
    let mut seen = std::collections::BTreeMap::new();
    let mut with_target = (false, false);
    for bytes in recordings_of_every_channel() {
        let (_, msgs) = uwhunt::record::read_messages(&bytes).unwrap();
        for m in &msgs {
            let decoded = Message::decode(m.channel, &m.data).unwrap();
            let mut mine = Vec::new();
            assert_eq!(decoded.encode(&mut mine), m.channel);
            let mut theirs = Vec::new();
            decoded.write_named(&mut theirs).unwrap();
            assert_eq!(mine, theirs, "{:?}", m.channel);
            assert_eq!(mine, m.data, "{:?}", m.channel);
            *seen.entry(m.channel).or_insert(0u32) += 1;
            match &decoded {
                Message::RunStart(r) => {
                    with_target.0 |= r.model.as_ref().is_some_and(|m| m.target_net.is_some())
                }
                Message::TrainEpisode(e) => with_target.1 |= e.target.is_some(),
                _ => {}
            }
        }
    }
    for c in ALL_CHANNELS {
        assert!(
            seen.get(&c).is_some_and(|&n| n > 0),
            "no message on {c:?}: {seen:?}"
        );
    }
    assert!(seen[&uwhunt::msg::Channel::SimStep] > 10, "{seen:?}");
    assert!(seen[&uwhunt::msg::Channel::Packet] > 100, "{seen:?}");
    assert_eq!(with_target, (true, true), "the optional parts were encoded");
}

/// Each channel's JSON Schema names exactly the fields of its `message!` declaration, and
/// requires every one but those left out when empty.
#[test]
fn every_schema_names_the_declared_fields() {
    use uwhunt::msg::ALL_CHANNELS;
    for c in ALL_CHANNELS {
        let schema: J = serde_json::from_str(SCHEMAS[c as usize]).unwrap();
        let props: std::collections::BTreeSet<&str> = schema["properties"]
            .as_object()
            .expect("properties")
            .keys()
            .map(String::as_str)
            .collect();
        let fields: std::collections::BTreeSet<&str> = c.fields().iter().copied().collect();
        assert_eq!(props, fields, "{}", CHANNELS[c as usize].file);
        let required: std::collections::BTreeSet<&str> = schema["required"]
            .as_array()
            .expect("required")
            .iter()
            .map(|v| v.as_str().expect("a name"))
            .collect();
        let want: std::collections::BTreeSet<&str> = fields
            .iter()
            .copied()
            .filter(|f| !c.omitted_when_empty().contains(f))
            .collect();
        assert_eq!(required, want, "{}", CHANNELS[c as usize].file);
        assert_eq!(schema["additionalProperties"], J::Bool(false));
    }
}
