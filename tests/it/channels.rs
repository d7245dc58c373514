//! Channels that are not uwhunt's: readers skip them (an operator's notes beside a run), and a
//! filtered copy that lacks what replay or export needs is refused with what it lacks (exit 2).

use std::collections::BTreeMap;
use std::path::Path;

use crate::cli::uwhunt;
use crate::{repo, scratch, text};

/// A copy of `src` written by the `mcap` crate's writer, keeping the messages `keep` accepts
/// (by topic) and, with `notes`, adding an `/operator/notes` json channel: a note before
/// everything (log time 0) and one after every 50th message.
pub(crate) fn copy(src: &Path, keep: impl Fn(&str) -> bool, notes: bool) -> Vec<u8> {
    let bytes = std::fs::read(src).expect("the golden reads");
    let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).expect("a writer");
    let notes_id = w
        .add_channel(0, "/operator/notes", "json", &BTreeMap::new())
        .expect("a channel");
    let mut ids: BTreeMap<String, u16> = BTreeMap::new();
    let mut seq = 0u32;
    let mut note = |w: &mut mcap::Writer<_>, t: u64| {
        let header = mcap::records::MessageHeader {
            channel_id: notes_id,
            sequence: seq,
            log_time: t,
            publish_time: t,
        };
        let body = format!("{{\"note\": {seq}}}");
        w.write_to_known_channel(&header, body.as_bytes())
            .expect("a note");
        seq += 1;
    };
    if notes {
        note(&mut w, 0);
    }
    for (i, m) in mcap::MessageStream::new(&bytes)
        .expect("the golden streams")
        .enumerate()
    {
        let m = m.expect("an intact message");
        let topic = m.channel.topic.clone();
        if keep(&topic) {
            let id = match ids.get(&topic) {
                Some(id) => *id,
                None => {
                    let schema = m
                        .channel
                        .schema
                        .as_ref()
                        .expect("uwhunt channels have schemas");
                    let sid = w
                        .add_schema(&schema.name, &schema.encoding, &schema.data)
                        .expect("a schema");
                    let id = w
                        .add_channel(sid, &topic, &m.channel.message_encoding, &BTreeMap::new())
                        .expect("a channel");
                    ids.insert(topic, id);
                    id
                }
            };
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            };
            w.write_to_known_channel(&header, &m.data).expect("copied");
        }
        if notes && i % 50 == 49 {
            note(&mut w, m.log_time);
        }
    }
    w.finish().expect("finished");
    w.into_inner().into_inner()
}

#[test]
fn an_extra_channel_passes_info_replay_and_export() {
    let dir = scratch("channels-extra");
    let golden = repo().join("recordings/acoustic-disturbed.mcap");
    std::fs::write(dir.join("notes.mcap"), copy(&golden, |_| true, true)).unwrap();
    let o = uwhunt(&["info", "notes.mcap", "--json"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["uwhunt"], true, "{v}");
    assert_eq!(v["other_channels"], serde_json::json!(["/operator/notes"]));
    let o = uwhunt(&["info", "notes.mcap"], &dir);
    assert!(
        text(&o).contains("replay and export skip them"),
        "{}",
        text(&o)
    );
    let o = uwhunt(&["replay", "notes.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let plain = uwhunt(&["replay", golden.to_str().unwrap()], &dir);
    assert_eq!(
        text(&o),
        text(&plain),
        "the same messages compared as the golden's"
    );
    if cfg!(feature = "rerun") {
        let o = uwhunt(&["export", "notes.mcap", "-o", "notes.rrd"], &dir);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        assert!(dir.join("notes.rrd").exists());
    }
    // A changed message is still caught beside the notes.
    let mut tampered = uwhunt::record::read_messages(&std::fs::read(&golden).unwrap())
        .unwrap()
        .1;
    let k = tampered
        .iter()
        .position(|m| m.channel == uwhunt::msg::Channel::EpisodeEnd)
        .unwrap();
    let mut end: uwhunt::msg::EpisodeEnd = rmp_serde::from_slice(&tampered[k].data).unwrap();
    end.slots += 1;
    tampered[k].data = rmp_serde::to_vec_named(&end).unwrap();
    std::fs::write(
        dir.join("t.mcap"),
        uwhunt::record::write_raw_recording(&tampered).unwrap(),
    )
    .unwrap();
    std::fs::write(
        dir.join("t-notes.mcap"),
        copy(&dir.join("t.mcap"), |_| true, true),
    )
    .unwrap();
    let o = uwhunt(&["replay", "t-notes.mcap"], &dir);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("field slots"), "{}", text(&o));
}

#[test]
fn filtered_copies_are_described_and_refused_with_what_they_lack() {
    let dir = scratch("channels-filtered");
    let golden = repo().join("recordings/acoustic-disturbed.mcap");
    std::fs::write(
        dir.join("steps.mcap"),
        copy(&golden, |t| t == "/sim/step", false),
    )
    .unwrap();
    let o = uwhunt(&["info", "steps.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(text(&o).contains("/sim/step"), "{}", text(&o));
    assert!(text(&o).contains("no /run/start"), "{}", text(&o));
    let mut commands = vec![vec!["replay", "steps.mcap"]];
    if cfg!(feature = "rerun") {
        commands.push(vec!["export", "steps.mcap", "-o", "s.rrd"]);
    }
    for args in commands {
        let o = uwhunt(&args, &dir);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert!(text(&o).contains("no /run/start"), "{}", text(&o));
        assert!(
            text(&o).contains("replay and export need it"),
            "{}",
            text(&o)
        );
        assert!(!dir.join("s.rrd").exists());
    }
    // With its /run/start but without the packets the run wrote: replay names the channel.
    std::fs::write(
        dir.join("nopackets.mcap"),
        copy(&golden, |t| t != "/acoustic/packet", false),
    )
    .unwrap();
    let o = uwhunt(&["replay", "nopackets.mcap"], &dir);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("holds no /acoustic/packet messages"),
        "{}",
        text(&o)
    );
    // Nothing to draw: only the run's start and end.
    std::fs::write(
        dir.join("bare.mcap"),
        copy(&golden, |t| t.starts_with("/run/"), false),
    )
    .unwrap();
    if cfg!(feature = "rerun") {
        let o = uwhunt(&["export", "bare.mcap", "-o", "b.rrd"], &dir);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(text(&o).contains("nothing to export"), "{}", text(&o));
        assert!(!dir.join("b.rrd").exists());
    }
}
