//! The directory of a `uwhunt paper` grid, split into units that run anywhere (one process, a
//! Slurm job array, a Kubernetes Indexed Job) and merge into one report.
//!
//! ```text
//! DIR/plan.json                      the plan: every unit with its index and digest
//! DIR/units/<name>/unit.json         a complete unit's manifest (written last)
//! DIR/units/<name>/result.msgpack    its result (what the report reads)
//! DIR/units/<name>/<name>.uwm        a training unit's model file ...
//! DIR/units/<name>/<name>.train.mcap ... and its training recording
//! DIR/units/.partial-<name>.<id>/    a unit being written (or one that was killed)
//! ```
//!
//! A unit is written into its `.partial-` directory and appears under its final name by one
//! rename of the whole directory, after its manifest (every file's size and CRC-32, and the
//! manifest's own CRC-32) is written and every file synced. A unit killed half-way therefore
//! leaves nothing under its final name; the next attempt removes the leftovers and runs again.
//! A unit is *complete* when its directory verifies: the manifest reads back as written, it was
//! made by this program version for the plan's unit digest (what the unit computes: its
//! config, the evaluation episodes, the program version), and every file has its size and CRC.
//!
//! The unit directories are named by what they compute, not by their index, so a plan with
//! more seeds finds the units of the smaller one complete; the index is the unit's position in
//! the plan (the Slurm array index).

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::fnv1a64;

mod staging;

pub use staging::*;

pub const PLAN_FILE: &str = "plan.json";
pub const UNITS_DIR: &str = "units";
pub const MANIFEST_FILE: &str = "unit.json";
pub const RESULT_FILE: &str = "result.msgpack";
pub const PLAN_FORMAT: &str = "uwhunt-paper-plan/1";
pub const UNIT_FORMAT: &str = "uwhunt-paper-unit/1";
const PARTIAL_PREFIX: &str = ".partial-";

/// What a unit computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UnitKind {
    /// One cell trained with one seed, its never-learning twin and the greedy evaluations.
    Run,
    /// The reference teams (pursuit, random turns) and the measured conditions of one
    /// condition (delay model x disturbance level) and seed.
    Reference,
}

/// One unit of the plan.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanUnit {
    /// The unit's position in the plan: its Slurm array index and Kubernetes completion index.
    pub index: u32,
    pub kind: UnitKind,
    /// The directory name under `units/`.
    pub name: String,
    /// The cell (for a reference unit: the first cell of its condition).
    pub cell: String,
    pub seed: u64,
    /// The digest of the unit's config (the cell's training config with this seed).
    pub config_digest: String,
    /// What the unit computes: see [`unit_digest`].
    pub unit_digest: String,
}

/// `plan.json`: everything a unit needs to run, with no other flag.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    pub format: String,
    pub program_version: String,
    /// The build's source digest ([`crate::msg::SOURCE_DIGEST`]).
    pub source_digest: String,
    /// The base config (before the grid sets delay, disturbance and observation per cell),
    /// canonical TOML, and its digest.
    pub config_digest: String,
    pub config_toml: String,
    pub seeds: Vec<u64>,
    pub levels: Vec<f64>,
    pub baseline: bool,
    pub eval_episodes: u32,
    pub units: Vec<PlanUnit>,
    /// A sweep's plan (`uwhunt sweep`): the experiment file it was made of; absent for the
    /// paper's grid (whose plans are as they were).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub experiment: Option<SweepPlan>,
    /// FNV-1a of this JSON with this field empty: a plan edited by hand is refused.
    pub plan_digest: String,
}

/// What a sweep's plan holds of its experiment file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepPlan {
    pub name: String,
    /// The experiment file as it was planned (the plan's seeds, training and evaluation
    /// episodes override its own).
    pub file_toml: String,
    /// The pre-registration: the digest of the design and hypotheses, their tests' rules and
    /// alpha, under the scheme `registration` says.
    pub hypotheses_digest: String,
    /// What the digest covers: 1 (the first plans of issue 24: the hypotheses, the rules and
    /// alpha) or 2 (also the reference team, the checks, the tuning seeds, the base config, the
    /// factors and the treatments). Absent in a plan of scheme 1.
    #[serde(default = "scheme_one", skip_serializing_if = "is_scheme_one")]
    pub registration: u32,
    /// The hypotheses were written (or changed) after results of this directory existed, so
    /// the report's verdicts are exploratory.
    pub exploratory: bool,
    /// For an exploratory plan: the digest of the plan whose results existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replaces: Option<String>,
}

fn scheme_one() -> u32 {
    1
}

fn is_scheme_one(s: &u32) -> bool {
    *s == 1
}

/// One file of a unit, as its manifest lists it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileEntry {
    pub name: String,
    pub bytes: u64,
    /// CRC-32 (IEEE), 8 hex digits.
    pub crc32: String,
}

/// `unit.json`: a complete unit's manifest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub format: String,
    pub program_version: String,
    pub source_digest: String,
    /// The index the unit had in the plan that ran it.
    pub index: u32,
    pub kind: UnitKind,
    pub name: String,
    pub seed: u64,
    pub unit_digest: String,
    /// Every other file of the unit directory, sorted by name.
    pub files: Vec<FileEntry>,
    /// CRC-32 of this JSON with this field empty.
    pub manifest_crc32: String,
}

/// Why a paper directory cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    #[error(transparent)]
    Io(#[from] crate::record::IoError),
    #[error("{path}: not a plan: {why}")]
    BadPlan { path: String, why: String },
    #[error("unit {index} ({name}): {why}")]
    Unit {
        index: u32,
        name: String,
        why: String,
    },
}

fn io_err(what: &'static str, p: &Path) -> impl FnOnce(std::io::Error) -> GridError {
    let f = crate::record::IoError::at(what, p);
    move |source| GridError::Io(f(source))
}

/// What a unit computes, hashed: its kind, its config digest, the evaluation episodes and the
/// program version. Two plans with the same unit digest share the unit.
pub fn unit_digest(
    kind: UnitKind,
    config_digest: &str,
    eval_episodes: u32,
    version: &str,
) -> String {
    let kind = match kind {
        UnitKind::Run => "run",
        UnitKind::Reference => "reference",
    };
    let text = format!("{kind}\n{config_digest}\n{eval_episodes}\n{version}\n");
    format!("{:016x}", fnv1a64(text.as_bytes()))
}

/// This build: the program version and the source digest, `0.1.0+src.0123456789abcdef`.
pub fn build() -> String {
    format!(
        "{}+src.{}",
        crate::msg::PROGRAM_VERSION,
        crate::msg::SOURCE_DIGEST
    )
}

fn crc_hex(bytes: &[u8]) -> String {
    format!("{:08x}", crc32fast::hash(bytes))
}

impl Plan {
    /// Fills in `plan_digest`.
    pub fn seal(mut self) -> Plan {
        self.plan_digest = String::new();
        let body = serde_json::to_string(&self).expect("a plan encodes");
        self.plan_digest = format!("{:016x}", fnv1a64(body.as_bytes()));
        self
    }

    /// The JSON written to `plan.json`.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("a plan encodes");
        s.push('\n');
        s
    }

    /// Reads a plan from its JSON, checking its format and digest (not the program version:
    /// see [`Plan::check_version`]).
    pub fn from_json(text: &str, path: &Path) -> Result<Plan, GridError> {
        let bad = |why: String| GridError::BadPlan {
            path: path.display().to_string(),
            why,
        };
        let plan: Plan =
            serde_json::from_str(text).map_err(|e| bad(format!("it does not parse: {e}")))?;
        if plan.format != PLAN_FORMAT {
            return Err(bad(format!(
                "format {:?}, this program reads {PLAN_FORMAT:?}",
                plan.format
            )));
        }
        let sealed = plan.clone().seal();
        if sealed.plan_digest != plan.plan_digest {
            return Err(bad(format!(
                "its digest is {} but its content hashes to {}: it was changed after \
                 `uwhunt paper plan` wrote it",
                plan.plan_digest, sealed.plan_digest
            )));
        }
        for (k, u) in plan.units.iter().enumerate() {
            if u.index as usize != k {
                return Err(bad(format!("unit {k} has index {}", u.index)));
            }
        }
        Ok(plan)
    }

    /// Refuses a plan made by another build (program version or source): its units would
    /// compute other numbers.
    pub fn check_version(&self, path: &Path) -> Result<(), GridError> {
        if self.program_version != crate::msg::PROGRAM_VERSION
            || self.source_digest != crate::msg::SOURCE_DIGEST
        {
            return Err(GridError::BadPlan {
                path: path.display().to_string(),
                why: format!(
                    "made by uwhunt {}+src.{}, this is uwhunt {}: plan again with this build",
                    self.program_version,
                    self.source_digest,
                    build()
                ),
            });
        }
        Ok(())
    }
}

/// Writes `dir/plan.json` atomically.
pub fn write_plan(dir: &Path, plan: &Plan) -> Result<PathBuf, GridError> {
    std::fs::create_dir_all(dir.join(UNITS_DIR)).map_err(io_err("cannot create", dir))?;
    let path = dir.join(PLAN_FILE);
    crate::record::write_atomic(&path, plan.to_json().as_bytes())?;
    Ok(path)
}

/// Reads `dir/plan.json` (format, digest and program version checked).
pub fn read_plan(dir: &Path) -> Result<Plan, GridError> {
    let plan = read_plan_of_any_build(dir)?;
    plan.check_version(&dir.join(PLAN_FILE))?;
    Ok(plan)
}

/// Reads a plan made by any build (what a report of finished units may read: see
/// [`unit_state_of`]).
pub fn read_plan_of_any_build(dir: &Path) -> Result<Plan, GridError> {
    let path = dir.join(PLAN_FILE);
    let text = std::fs::read_to_string(&path).map_err(io_err("cannot read the plan", &path))?;
    Plan::from_json(&text, &path)
}

impl Plan {
    /// The build that made the plan (and so computes its units): `version+src.digest`.
    pub fn build(&self) -> String {
        format!("{}+src.{}", self.program_version, self.source_digest)
    }
}

/// A unit's final directory.
pub fn unit_dir(dir: &Path, unit: &PlanUnit) -> PathBuf {
    dir.join(UNITS_DIR).join(&unit.name)
}

fn sync_dir(path: &Path) -> Result<(), GridError> {
    std::fs::File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(io_err("cannot sync", path))
}

/// The state of one unit on disk.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum UnitState {
    Complete(Manifest),
    /// No directory under the final name (never run, running, or killed).
    Missing,
    /// A directory that does not verify: the file and what is wrong with it.
    Bad {
        file: String,
        why: String,
    },
}

impl fmt::Display for UnitState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UnitState::Complete(_) => write!(f, "complete"),
            UnitState::Missing => write!(f, "missing"),
            UnitState::Bad { file, why } => write!(f, "bad: {file}: {why}"),
        }
    }
}

/// Checks a manifest's bytes: it must read back as written, with its own CRC.
pub fn parse_manifest(bytes: &[u8]) -> Result<Manifest, String> {
    let text = std::str::from_utf8(bytes).map_err(|e| format!("not UTF-8 text: {e}"))?;
    let m: Manifest = serde_json::from_str(text).map_err(|e| format!("does not parse: {e}"))?;
    if manifest_json(&m) != text {
        return Err("does not read back as written (altered?)".into());
    }
    let want = manifest_crc(&m);
    if m.manifest_crc32 != want {
        return Err(format!(
            "CRC-32 of its content is {want}, it says {}",
            m.manifest_crc32
        ));
    }
    if m.format != UNIT_FORMAT {
        return Err(format!(
            "format {:?}, this program reads {UNIT_FORMAT:?}",
            m.format
        ));
    }
    Ok(m)
}

fn manifest_json(m: &Manifest) -> String {
    let mut s = serde_json::to_string_pretty(m).expect("a manifest encodes");
    s.push('\n');
    s
}

fn manifest_crc(m: &Manifest) -> String {
    let mut blank = m.clone();
    blank.manifest_crc32 = String::new();
    crc_hex(manifest_json(&blank).as_bytes())
}

/// Verifies one unit of `plan` in `dir`.
pub fn unit_state(dir: &Path, unit: &PlanUnit) -> UnitState {
    unit_state_of(
        dir,
        unit,
        crate::msg::PROGRAM_VERSION,
        crate::msg::SOURCE_DIGEST,
    )
}

/// [`unit_state`] of a unit that the build `version+src.source` computes: a report may read
/// the complete units of a plan made by an earlier build (their numbers are that build's, and
/// the report says so), while running one takes this build.
pub fn unit_state_of(dir: &Path, unit: &PlanUnit, version: &str, source: &str) -> UnitState {
    let udir = unit_dir(dir, unit);
    if !udir.is_dir() {
        return UnitState::Missing;
    }
    let bad = |file: &Path, why: String| UnitState::Bad {
        file: file.display().to_string(),
        why,
    };
    let mpath = udir.join(MANIFEST_FILE);
    let bytes = match std::fs::read(&mpath) {
        Ok(b) => b,
        Err(e) => return bad(&mpath, format!("cannot read: {e}")),
    };
    let m = match parse_manifest(&bytes) {
        Ok(m) => m,
        Err(why) => return bad(&mpath, why),
    };
    if let Some(why) = manifest_problem(&m, unit, version, source) {
        return bad(&mpath, why);
    }
    for f in &m.files {
        if f.name.contains('/') || f.name.contains('\\') || f.name.starts_with('.') {
            return bad(
                &mpath,
                format!("lists a file outside the unit: {:?}", f.name),
            );
        }
        let path = udir.join(&f.name);
        if let Some(why) = file_problem(&path, f) {
            return bad(&path, why);
        }
    }
    UnitState::Complete(m)
}

/// Why a well-formed manifest is not this unit's, of this build, with its result; if it is.
fn manifest_problem(m: &Manifest, unit: &PlanUnit, version: &str, source: &str) -> Option<String> {
    if m.unit_digest != unit.unit_digest
        || m.name != unit.name
        || m.kind != unit.kind
        || m.seed != unit.seed
    {
        return Some(format!(
            "made for another unit (digest {}, the plan's is {}): another config, \
             --eval-episodes or program version",
            m.unit_digest, unit.unit_digest
        ));
    }
    if m.program_version != version || m.source_digest != source {
        return Some(format!(
            "made by uwhunt {}+src.{}, this is uwhunt {version}+src.{source}",
            m.program_version, m.source_digest,
        ));
    }
    if !m.files.iter().any(|f| f.name == RESULT_FILE) {
        return Some(format!("lists no {RESULT_FILE}"));
    }
    None
}

/// Why the file at `path` is not the one the manifest lists (unreadable, another size, another
/// CRC-32); if it is.
fn file_problem(path: &Path, f: &FileEntry) -> Option<String> {
    let data = match std::fs::read(path) {
        Ok(d) => d,
        Err(e) => return Some(format!("cannot read: {e}")),
    };
    if data.len() as u64 != f.bytes {
        return Some(format!(
            "{} bytes, the manifest says {} (truncated or appended to)",
            data.len(),
            f.bytes
        ));
    }
    let crc = crc_hex(&data);
    if crc != f.crc32 {
        return Some(format!(
            "CRC-32 {crc}, the manifest says {} (the bytes changed)",
            f.crc32
        ));
    }
    None
}

/// Reads a complete unit's result bytes (after [`unit_state`] said complete).
pub fn read_result(dir: &Path, unit: &PlanUnit) -> Result<Vec<u8>, GridError> {
    let p = unit_dir(dir, unit).join(RESULT_FILE);
    std::fs::read(&p).map_err(io_err("cannot read", &p))
}

/// Units given as a Slurm array spec: `0-3,5,7-8` (empty for none).
pub fn array_spec(indices: &[u32]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut k = 0;
    while k < indices.len() {
        let start = indices[k];
        let mut end = start;
        while k + 1 < indices.len() && indices[k + 1] == end + 1 {
            k += 1;
            end = indices[k];
        }
        parts.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        k += 1;
    }
    parts.join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit() -> PlanUnit {
        PlanUnit {
            index: 0,
            kind: UnitKind::Reference,
            name: "ref-none-tau0-s1".into(),
            cell: "none-tau0-modified".into(),
            seed: 1,
            config_digest: "00".into(),
            unit_digest: unit_digest(UnitKind::Reference, "00", 4, &build()),
        }
    }

    #[test]
    fn array_specs() {
        assert_eq!(array_spec(&[]), "");
        assert_eq!(array_spec(&[3]), "3");
        assert_eq!(array_spec(&[0, 1, 2, 3, 5, 7, 8]), "0-3,5,7-8");
    }

    #[test]
    fn unit_digest_depends_on_what_the_unit_computes() {
        let a = unit_digest(UnitKind::Run, "ab", 200, "1");
        assert_ne!(a, unit_digest(UnitKind::Reference, "ab", 200, "1"));
        assert_ne!(a, unit_digest(UnitKind::Run, "ac", 200, "1"));
        assert_ne!(a, unit_digest(UnitKind::Run, "ab", 201, "1"));
        assert_ne!(a, unit_digest(UnitKind::Run, "ab", 200, "2"));
    }

    /// Every single-bit flip of a manifest is refused; so is a plan edited after sealing.
    #[test]
    fn every_bit_flip_of_a_manifest_is_refused() {
        let dir = std::env::temp_dir().join(format!("uwhunt-grid-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let u = unit();
        let (st, left) = Staging::begin(&dir, &u).expect("staging");
        assert_eq!(left, Leftovers::default());
        std::fs::write(st.path().join("extra.bin"), b"abc").expect("write");
        st.commit(&dir, &u, b"result").expect("commit");
        assert!(matches!(unit_state(&dir, &u), UnitState::Complete(_)));
        let mpath = unit_dir(&dir, &u).join(MANIFEST_FILE);
        let bytes = std::fs::read(&mpath).expect("manifest");
        assert!(parse_manifest(&bytes).is_ok());
        for bit in 0..bytes.len() * 8 {
            let mut b = bytes.clone();
            b[bit / 8] ^= 1 << (bit % 8);
            assert!(parse_manifest(&b).is_err(), "bit {bit} flipped passes");
        }
        // A file truncated or flipped is named.
        let extra = unit_dir(&dir, &u).join("extra.bin");
        std::fs::write(&extra, b"ab").expect("truncate");
        match unit_state(&dir, &u) {
            UnitState::Bad { file, why } => {
                assert!(
                    file.ends_with("extra.bin") && why.contains("2 bytes"),
                    "{file}: {why}"
                )
            }
            s => panic!("{s:?}"),
        }
        std::fs::write(&extra, b"abd").expect("flip");
        match unit_state(&dir, &u) {
            UnitState::Bad { file, why } => {
                assert!(
                    file.ends_with("extra.bin") && why.contains("CRC"),
                    "{file}: {why}"
                )
            }
            s => panic!("{s:?}"),
        }
        // A unit made for another digest is not this plan's.
        let mut other = u.clone();
        std::fs::write(&extra, b"abc").expect("restore");
        other.unit_digest = "ffff".into();
        assert!(matches!(unit_state(&dir, &other), UnitState::Bad { .. }));
        // A second attempt that finishes after the first keeps the first's directory.
        let (st, _) = Staging::begin(&dir, &u).expect("staging");
        std::fs::write(st.path().join("extra.bin"), b"abc").expect("write");
        let p = st.path().to_path_buf();
        assert!(matches!(
            st.commit(&dir, &u, b"result").expect("commit"),
            Committed::AlreadyComplete(_)
        ));
        assert!(!p.exists());
        // Leftovers of a killed attempt on this host are removed by the next one; another
        // host's (maybe running) are left alone; an uncommitted staging directory is removed
        // when dropped.
        let units = dir.join(UNITS_DIR);
        let dead = units.join(format!(
            "{PARTIAL_PREFIX}{}.{}-{}-1",
            u.name,
            host(),
            u32::MAX
        ));
        let elsewhere = units.join(format!("{PARTIAL_PREFIX}{}.otherhost-1-1", u.name));
        std::fs::create_dir(&dead).expect("leftover");
        std::fs::create_dir(&elsewhere).expect("leftover");
        let (st, left) = Staging::begin(&dir, &u).expect("staging");
        assert_eq!(
            left,
            Leftovers {
                removed: 1,
                others: 1
            }
        );
        assert!(!dead.exists() && elsewhere.exists());
        let p = st.path().to_path_buf();
        drop(st);
        assert!(!p.exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_plan_edited_after_sealing_is_refused() {
        let plan = Plan {
            format: PLAN_FORMAT.into(),
            program_version: crate::msg::PROGRAM_VERSION.into(),
            source_digest: crate::msg::SOURCE_DIGEST.into(),
            config_digest: "00".into(),
            config_toml: String::new(),
            seeds: vec![1],
            levels: vec![0.0],
            baseline: true,
            eval_episodes: 4,
            units: vec![unit()],
            experiment: None,
            plan_digest: String::new(),
        }
        .seal();
        let p = Path::new("plan.json");
        let json = plan.to_json();
        assert_eq!(Plan::from_json(&json, p).expect("reads"), plan);
        let edited = json.replace("\"eval_episodes\": 4", "\"eval_episodes\": 5");
        assert_ne!(edited, json);
        let e = Plan::from_json(&edited, p).expect_err("edited").to_string();
        assert!(e.contains("changed after"), "{e}");
    }
}
