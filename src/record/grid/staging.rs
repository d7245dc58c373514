//! Staging a unit: its `.partial-` directory, the leftovers of dead attempts, and the one
//! rename that commits it.

use super::*;
use crate::record::fault::{self, Op};

/// A unit being written: files go into [`Staging::path`]; [`Staging::commit`] writes the
/// result and the manifest and renames the directory to its final name. Dropped without a
/// commit, it removes its directory; killed outright, it leaves only the `.partial-` name.
#[derive(Debug)]
pub struct Staging {
    path: PathBuf,
    committed: bool,
}

/// This host's name for attempt names: `/proc/sys/kernel/hostname` (Linux), else `$HOSTNAME`,
/// with anything but letters, digits and `_` made `_`.
pub(super) fn host() -> String {
    let raw = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_default();
    let h: String = raw
        .trim()
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if h.is_empty() { "host".into() } else { h }
}

/// A name no other attempt uses: host, process id and the clock (never recorded).
pub(super) fn attempt_id() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!("{}-{}-{nanos}", host(), std::process::id())
}

/// Whether the attempt that made `.partial-<name>.<id>` is gone: it ran on this host, and its
/// process is this one (one process never runs a unit twice at once) or no longer exists.
/// Attempts on other hosts are never judged gone: they may still be running.
pub(super) fn attempt_gone(id: &str) -> bool {
    let mut parts = id.rsplitn(3, '-');
    let (Some(_nanos), Some(pid), Some(h)) = (parts.next(), parts.next(), parts.next()) else {
        return false;
    };
    let Ok(pid) = pid.parse::<u32>() else {
        return false;
    };
    h == host() && (pid == std::process::id() || !Path::new(&format!("/proc/{pid}")).exists())
}

/// The partial directories of `unit` under `dir/units`: (gone attempts, others).
pub(super) fn partials(
    dir: &Path,
    unit: &PlanUnit,
) -> Result<(Vec<PathBuf>, Vec<PathBuf>), GridError> {
    let units = dir.join(UNITS_DIR);
    let prefix = format!("{PARTIAL_PREFIX}{}.", unit.name);
    let (mut gone, mut other) = (Vec::new(), Vec::new());
    for e in std::fs::read_dir(&units).map_err(io_err("cannot list", &units))? {
        let e = e.map_err(io_err("cannot list", &units))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(id) = name.strip_prefix(&prefix) {
            if attempt_gone(id) {
                gone.push(e.path());
            } else {
                other.push(e.path());
            }
        }
    }
    Ok((gone, other))
}

/// How a commit ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Committed {
    /// This attempt's directory is the unit's now.
    Written(PathBuf),
    /// Another attempt completed the unit first; this one's copy was dropped.
    AlreadyComplete(PathBuf),
}

/// What [`Staging::begin`] found of earlier attempts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Leftovers {
    /// Partial directories of killed attempts on this host, removed.
    pub removed: usize,
    /// Partial directories of attempts that may still run (elsewhere), left alone.
    pub others: usize,
}

impl Staging {
    /// Starts writing `unit`: removes the partial directories of earlier attempts on this host
    /// whose process is gone (killed half-way), leaves any other attempt's alone, and creates a
    /// fresh `.partial-` directory.
    pub fn begin(dir: &Path, unit: &PlanUnit) -> Result<(Staging, Leftovers), GridError> {
        let units = dir.join(UNITS_DIR);
        std::fs::create_dir_all(&units).map_err(io_err("cannot create", &units))?;
        let (gone, other) = partials(dir, unit)?;
        for p in &gone {
            std::fs::remove_dir_all(p).map_err(io_err("cannot remove", p))?;
        }
        let path = units.join(format!("{PARTIAL_PREFIX}{}.{}", unit.name, attempt_id()));
        fault::check(Op::Create)
            .and_then(|()| std::fs::create_dir(&path))
            .map_err(io_err("cannot create", &path))?;
        Ok((
            Staging {
                path,
                committed: false,
            },
            Leftovers {
                removed: gone.len(),
                others: other.len(),
            },
        ))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Every file of the staging directory (not the hidden ones), synced, with its size and
    /// CRC-32, in name order.
    fn file_entries(&self) -> Result<Vec<FileEntry>, GridError> {
        let mut names: Vec<String> = Vec::new();
        for e in std::fs::read_dir(&self.path).map_err(io_err("cannot list", &self.path))? {
            let e = e.map_err(io_err("cannot list", &self.path))?;
            let name = e.file_name().to_string_lossy().into_owned();
            if e.path().is_file() && !name.starts_with('.') {
                names.push(name);
            }
        }
        names.sort();
        let mut files = Vec::with_capacity(names.len());
        for name in names {
            let p = self.path.join(&name);
            let data = std::fs::read(&p).map_err(io_err("cannot read", &p))?;
            // Opened for writing: some systems sync only through a handle that may write.
            std::fs::OpenOptions::new()
                .write(true)
                .open(&p)
                .and_then(|f| fault::check(Op::Sync).and_then(|()| f.sync_all()))
                .map_err(io_err("cannot sync", &p))?;
            files.push(FileEntry {
                name,
                bytes: data.len() as u64,
                crc32: crc_hex(&data),
            });
        }
        Ok(files)
    }

    /// Writes `result` and the manifest, syncs every file, and renames the directory to the
    /// unit's final name (replacing a bad or stale unit directory there; a complete one, which
    /// another attempt wrote meanwhile, is kept and this copy dropped).
    pub fn commit(
        mut self,
        dir: &Path,
        unit: &PlanUnit,
        result: &[u8],
    ) -> Result<Committed, GridError> {
        let rpath = self.path.join(RESULT_FILE);
        fault::check(Op::Write)
            .and_then(|()| std::fs::write(&rpath, result))
            .map_err(io_err("cannot write", &rpath))?;
        let files = self.file_entries()?;
        let mut m = Manifest {
            format: UNIT_FORMAT.into(),
            program_version: crate::msg::PROGRAM_VERSION.into(),
            source_digest: crate::msg::SOURCE_DIGEST.into(),
            index: unit.index,
            kind: unit.kind,
            name: unit.name.clone(),
            seed: unit.seed,
            unit_digest: unit.unit_digest.clone(),
            files,
            manifest_crc32: String::new(),
        };
        m.manifest_crc32 = manifest_crc(&m);
        let mpath = self.path.join(MANIFEST_FILE);
        let mut f = fault::check(Op::Create)
            .and_then(|()| std::fs::File::create(&mpath))
            .map_err(io_err("cannot create", &mpath))?;
        fault::check(Op::Write)
            .and_then(|()| f.write_all(manifest_json(&m).as_bytes()))
            .and_then(|()| fault::check(Op::Sync))
            .and_then(|()| f.sync_all())
            .map_err(io_err("cannot write", &mpath))?;
        drop(f);
        sync_dir(&self.path)?;
        let target = unit_dir(dir, unit);
        let units = dir.join(UNITS_DIR);
        let complete = |t: &Path| {
            matches!(unit_state(dir, unit), UnitState::Complete(_)).then(|| t.to_path_buf())
        };
        if target.exists() {
            if let Some(t) = complete(&target) {
                // Another attempt finished first: keep its directory (the same bytes).
                return Ok(Committed::AlreadyComplete(t));
            }
            // A bad or stale directory: move it aside, put the new one in, remove the old.
            let aside = units.join(format!(".replaced-{}.{}", unit.name, attempt_id()));
            std::fs::rename(&target, &aside).map_err(io_err("cannot move aside", &target))?;
            fault::check(Op::Rename)
                .and_then(|()| std::fs::rename(&self.path, &target))
                .map_err(io_err("cannot rename", &self.path))?;
            self.committed = true;
            // Best effort from here: the unit is complete whatever happens to the old copy.
            let _ = std::fs::remove_dir_all(&aside);
        } else {
            match fault::check(Op::Rename).and_then(|()| std::fs::rename(&self.path, &target)) {
                Ok(()) => self.committed = true,
                // Another attempt renamed its directory into place in between.
                Err(e) => {
                    return complete(&target)
                        .map(Committed::AlreadyComplete)
                        .ok_or_else(|| io_err("cannot rename", &self.path)(e));
                }
            }
        }
        let _ = sync_dir(&units);
        Ok(Committed::Written(target))
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}

/// Where a training unit keeps its checkpoints (`units/.resume-<name>.<unit digest>/`): outside
/// its staging directory, so an attempt stopped by a signal (Slurm's before a time limit or a
/// preemption) leaves them for the next attempt to go on from; keyed by the unit's digest, so
/// another plan's checkpoints are never taken. Removed once the unit is complete.
pub fn resume_dir(dir: &Path, unit: &PlanUnit) -> PathBuf {
    dir.join(UNITS_DIR)
        .join(format!(".resume-{}.{}", unit.name, unit.unit_digest))
}
