//! A file that appears under its final name only when complete.

use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};

use super::fault::{self, Op, Out};

/// A file operation that failed: what was done, on which path, and the OS's error. The one IO
/// error of the crate: every error enum that touches files wraps it (`Io(IoError)`). Its one
/// line holds the OS's error, which is therefore not also its `source` (an error chain printed
/// with its causes says it once).
#[derive(Debug, thiserror::Error)]
#[error("{what} {}: {error}", path.display())]
pub struct IoError {
    pub what: &'static str,
    pub path: PathBuf,
    pub error: io::Error,
}

impl IoError {
    /// `map_err(IoError::at("cannot open", path))`.
    pub fn at(what: &'static str, path: &Path) -> impl FnOnce(io::Error) -> IoError + use<> {
        let path = path.to_path_buf();
        move |error| IoError { what, path, error }
    }
}

/// Writes `bytes` to `path` through an [`AtomicFile`]: the final name holds either the old file
/// or all of the new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    AtomicFile::written(path, bytes)?
        .rename()
        .map_err(IoError::at("cannot finish", path))
}

/// Files that appear together: each is written and synced under its temporary name as it is
/// added, and [`FileSet::commit`] renames them all, in the order added. A failure before the
/// renames leaves every final name as it was; put the file that marks the set complete (a
/// report's `report.md`) last.
#[derive(Debug, Default)]
pub struct FileSet {
    files: Vec<AtomicFile>,
}

impl FileSet {
    /// Writes `bytes` to `path`'s temporary file and syncs it.
    pub fn add(&mut self, path: &Path, bytes: &[u8]) -> Result<(), IoError> {
        self.files.push(AtomicFile::written(path, bytes)?);
        Ok(())
    }

    /// Renames every file to its name, in the order added.
    pub fn commit(self) -> Result<(), IoError> {
        for a in self.files {
            let target = a.target.clone();
            a.rename().map_err(IoError::at("cannot finish", &target))?;
        }
        Ok(())
    }
}

/// Writes to a temporary file beside the target (`.<name>.<pid>.tmp`) and renames it over the
/// target on [`AtomicFile::commit`]. Dropped without a commit (an error, a panic), it removes
/// the temporary file; killed outright, it leaves only the temporary name behind. Either way
/// the final name never holds a half-written file.
#[derive(Debug)]
pub struct AtomicFile {
    tmp: PathBuf,
    target: PathBuf,
    file: Option<Out>,
}

impl AtomicFile {
    pub fn create(target: &Path) -> io::Result<AtomicFile> {
        let name = target
            .file_name()
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "the path names no file"))?
            .to_string_lossy()
            .into_owned();
        let tmp = target.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
        fault::check(Op::Create)?;
        let file = File::create(&tmp)?;
        Ok(AtomicFile {
            tmp,
            target: target.to_path_buf(),
            file: Some(Out(file)),
        })
    }

    /// `bytes` written to `path`'s temporary file and synced: only [`AtomicFile::rename`] is
    /// left (what [`write_atomic`] and a [`FileSet`] do next).
    pub fn written(path: &Path, bytes: &[u8]) -> Result<AtomicFile, IoError> {
        use std::io::Write as _;
        let mut a = AtomicFile::create(path).map_err(IoError::at("cannot create", path))?;
        a.file()
            .write_all(bytes)
            .map_err(IoError::at("cannot write", path))?;
        AtomicFile::sync(a.take()).map_err(IoError::at("cannot finish", path))?;
        Ok(a)
    }

    /// The final name.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The temporary path being written.
    pub fn temp_path(&self) -> &Path {
        &self.tmp
    }

    /// The open file, to write into.
    pub fn file(&mut self) -> &mut Out {
        self.file.as_mut().expect("the file is open until commit")
    }

    /// Takes the file out (to hand to a writer); give it back with [`AtomicFile::commit_file`].
    pub fn take(&mut self) -> Out {
        self.file.take().expect("the file is taken once")
    }

    /// Syncs `file` (the one taken) and renames the temporary file to the target.
    pub fn commit_file(self, file: Out) -> io::Result<()> {
        Self::sync(file)?;
        self.rename()
    }

    /// Syncs and closes `file` (the one taken), so only [`AtomicFile::rename`] is left: what
    /// a command that writes two files does to both before renaming either.
    pub fn sync(file: Out) -> io::Result<()> {
        file.sync_all()
    }

    /// Renames the (synced) temporary file to the target.
    pub fn rename(mut self) -> io::Result<()> {
        fault::check(Op::Rename)?;
        std::fs::rename(&self.tmp, &self.target)?;
        self.tmp = PathBuf::new();
        Ok(())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.tmp.as_os_str().is_empty() {
            self.file.take();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
