//! A checkpoint's file: its body (the config, the trainer's state, the recording's messages so
//! far) and their encoding, hashed and versioned.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{CHECKPOINT_MAGIC, CHECKPOINT_VERSION, TrainError};
use crate::config::Config;
use crate::learn::train::{TrainState, TrainStateRef};
use crate::msg::{PROGRAM_VERSION, TrainEpisode};

/// The checkpoint's body, hashed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointBody {
    pub program_version: String,
    pub config_toml: String,
    pub record_all_slots: bool,
    pub state: TrainState,
    /// The recording's messages so far: zstd-compressed frames (channel u8, log time u64 LE,
    /// length u32 LE, bytes), one blob per checkpoint interval (msgpack `bin` each).
    #[serde(with = "bin_seq")]
    pub log: Vec<Vec<u8>>,
}

/// What a checkpoint is written from: the body by reference (the same msgpack as
/// [`CheckpointBody`]), so writing one copies neither the learner nor the log.
#[derive(Serialize)]
pub(super) struct CheckpointBodyRef<'a> {
    pub(super) program_version: &'a str,
    pub(super) config_toml: &'a str,
    pub(super) record_all_slots: bool,
    pub(super) state: TrainStateRef<'a>,
    #[serde(serialize_with = "bin_seq::serialize")]
    pub(super) log: &'a [Vec<u8>],
}

/// A sequence of msgpack `bin`s for a list of byte vectors.
mod bin_seq {
    use serde::de::{SeqAccess, Visitor};
    use serde::ser::SerializeSeq;
    use serde::{Deserializer, Serializer};

    struct Bin<'a>(&'a [u8]);
    impl serde::Serialize for Bin<'_> {
        fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            s.serialize_bytes(self.0)
        }
    }

    pub fn serialize<S: Serializer>(v: &[Vec<u8>], s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(v.len()))?;
        for b in v {
            seq.serialize_element(&Bin(b))?;
        }
        seq.end()
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<u8>>, D::Error> {
        struct Bytes(Vec<u8>);
        impl<'de> serde::Deserialize<'de> for Bytes {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                super::serde_bytes_compat::deserialize(d).map(Bytes)
            }
        }
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Vec<Vec<u8>>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a list of bytes")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut a: A) -> Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some(Bytes(b)) = a.next_element()? {
                    out.push(b);
                }
                Ok(out)
            }
        }
        d.deserialize_seq(V)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct CheckpointFile {
    magic: String,
    version: u32,
    /// FNV-1a 64 of `body`, 16 hex digits.
    hash: String,
    #[serde(with = "serde_bytes_compat")]
    body: Vec<u8>,
}

/// msgpack `bin` for a byte vector (rmp-serde writes `Vec<u8>` as an array otherwise).
mod serde_bytes_compat {
    use serde::{Deserializer, Serializer};
    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Vec<u8>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("bytes")
            }
            fn visit_bytes<E>(self, v: &[u8]) -> Result<Vec<u8>, E> {
                Ok(v.to_vec())
            }
            fn visit_byte_buf<E>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
                Ok(v)
            }
        }
        d.deserialize_byte_buf(V)
    }
}

impl CheckpointBody {
    /// The `/train/episode` records of the episodes the checkpoint holds, in order (what a
    /// caller that gathers them from `on_episode` missed before the checkpoint).
    pub fn train_episodes(&self) -> Result<Vec<TrainEpisode>, TrainError> {
        let bad = |why: String| TrainError::CheckpointContent { why };
        let mut out = Vec::new();
        for blob in &self.log {
            let msgs = crate::record::frame::blob_messages(blob).map_err(bad)?;
            for m in msgs
                .iter()
                .filter(|m| m.channel == crate::msg::Channel::TrainEpisode)
            {
                out.push(
                    rmp_serde::from_slice(&m.data)
                        .map_err(|e| bad(format!("a /train/episode does not decode: {e}")))?,
                );
            }
        }
        Ok(out)
    }

    /// The config of the checkpointed run.
    pub fn config(&self) -> Result<Config, TrainError> {
        Config::from_recorded_toml(&self.config_toml).map_err(|e| TrainError::CheckpointContent {
            why: format!("its config is refused: {e}"),
        })
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        CheckpointBodyRef {
            program_version: &self.program_version,
            config_toml: &self.config_toml,
            record_all_slots: self.record_all_slots,
            state: self.state.view(),
            log: &self.log,
        }
        .write_to(&mut out)
        .expect("writing to memory does not fail");
        out
    }

    /// Parses and checks a checkpoint (magic, version, hash, program version).
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<CheckpointBody, TrainError> {
        let bad = |why: String| TrainError::Checkpoint {
            path: path.to_path_buf(),
            why,
        };
        let f: CheckpointFile = rmp_serde::from_slice(bytes)
            .map_err(|e| bad(format!("not a uwhunt checkpoint ({e})")))?;
        if f.magic != CHECKPOINT_MAGIC {
            return Err(bad(format!(
                "not a uwhunt checkpoint (magic {:?})",
                f.magic
            )));
        }
        if f.version != CHECKPOINT_VERSION {
            return Err(bad(format!(
                "checkpoint version {} is not the supported {CHECKPOINT_VERSION}",
                f.version
            )));
        }
        let actual = format!("{:016x}", crate::config::fnv1a64(&f.body));
        if actual != f.hash {
            return Err(bad(format!(
                "content hash mismatch (stored {}, content {actual}): the file is damaged",
                f.hash
            )));
        }
        let body: CheckpointBody =
            rmp_serde::from_slice(&f.body).map_err(|e| bad(format!("cannot decode: {e}")))?;
        if body.program_version != PROGRAM_VERSION {
            return Err(bad(format!(
                "written by uwhunt {}, this is {PROGRAM_VERSION}: training on would not match",
                body.program_version
            )));
        }
        // A learning target's learner is there exactly when the config's target learns.
        let cfg = Config::from_recorded_toml(&body.config_toml)
            .map_err(|e| bad(format!("its config is refused: {e}")))?;
        let learns = cfg.policy.target == crate::config::TargetPolicyKind::Dqn;
        if learns != body.state.target_learner.is_some() {
            return Err(bad(format!(
                "its config has policy.target = {:?} but the state {} a target learner",
                cfg.policy.target,
                if learns { "lacks" } else { "holds" }
            )));
        }
        Ok(body)
    }
}

impl CheckpointBodyRef<'_> {
    /// Writes the checkpoint file ([`CheckpointFile`]'s msgpack, its body encoded once and
    /// written as it is, not copied into a second buffer).
    pub(super) fn write_to(&self, w: &mut impl Write) -> std::io::Result<()> {
        let body = rmp_serde::to_vec_named(self).expect("a checkpoint always serialises");
        let hash = format!("{:016x}", crate::config::fnv1a64(&body));
        let enc = |e: rmp::encode::ValueWriteError| std::io::Error::other(e.to_string());
        rmp::encode::write_map_len(w, 4).map_err(enc)?;
        rmp::encode::write_str(w, "magic").map_err(enc)?;
        rmp::encode::write_str(w, CHECKPOINT_MAGIC).map_err(enc)?;
        rmp::encode::write_str(w, "version").map_err(enc)?;
        rmp::encode::write_uint(w, u64::from(CHECKPOINT_VERSION)).map_err(enc)?;
        rmp::encode::write_str(w, "hash").map_err(enc)?;
        rmp::encode::write_str(w, &hash).map_err(enc)?;
        rmp::encode::write_str(w, "body").map_err(enc)?;
        let len = u32::try_from(body.len()).map_err(std::io::Error::other)?;
        rmp::encode::write_bin_len(w, len).map_err(enc)?;
        w.write_all(&body)
    }
}
