//! Outputs that cannot destroy anything: a run writes into a staging folder inside `--out` and
//! renames it to `OUT/<name>/` at the end; an existing `OUT/<name>/` is replaced only if it
//! carries the marker file a previous run wrote (and is a real folder, not a link). Nothing
//! outside `--out` is written, a failed run leaves nothing behind, and `--out` itself is removed
//! again if the run created it and failed.

use crate::text::path as shown;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The staging folders (and the `--out` folders made for them) of the outputs being written
/// now, so that a program interrupted by a signal can remove them ([`remove_unfinished`]).
static UNFINISHED: Mutex<Vec<(PathBuf, Vec<PathBuf>)>> = Mutex::new(Vec::new());

/// Removes the staging folders of every output still being written, and the `--out` folders
/// made for them if empty: for a signal handler, before the program exits (a killed run then
/// leaves nothing behind either).
pub fn remove_unfinished() {
    let list = match UNFINISHED.lock() {
        Ok(mut l) => std::mem::take(&mut *l),
        Err(p) => std::mem::take(&mut *p.into_inner()),
    };
    for (staging, created) in list {
        let _ = std::fs::remove_dir_all(&staging);
        for d in &created {
            let _ = std::fs::remove_dir(d);
        }
    }
}

pub(crate) fn register(staging: &Path, created: &[PathBuf]) {
    if let Ok(mut l) = UNFINISHED.lock() {
        l.push((staging.to_path_buf(), created.to_vec()));
    }
}

pub(crate) fn unregister(staging: &Path) {
    if let Ok(mut l) = UNFINISHED.lock() {
        l.retain(|(s, _)| s != staging);
    }
}

/// A regular file, not a link: how a marker, a case file or `sweep.json` is recognised as the
/// folder's own (a link to another folder's marker made a folder of the user's look like an
/// earlier run's output, which a run then replaced).
pub(crate) fn is_regular_file(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_file())
}

/// The file every run's output folder carries.
pub const MARKER: &str = ".passive-impedance-output";
/// The file every campaign folder (`passive-impedance sweep`) carries instead: a run never
/// replaces a campaign, and a campaign never resumes into a run's folder.
pub const CAMPAIGN_MARKER: &str = ".passive-impedance-campaign";

/// What an output folder of this crate holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Holds {
    /// A run's outputs (replaced by the next run).
    Run,
    /// A campaign's cases (resumed by the next run of the same sweep).
    Campaign,
}

impl Holds {
    pub fn marker(self) -> &'static str {
        match self {
            Holds::Run => MARKER,
            Holds::Campaign => CAMPAIGN_MARKER,
        }
    }
    fn other(self) -> Self {
        match self {
            Holds::Run => Holds::Campaign,
            Holds::Campaign => Holds::Run,
        }
    }
    fn what(self) -> &'static str {
        match self {
            Holds::Run => "a run's outputs",
            Holds::Campaign => "the cases of a campaign (passive-impedance sweep)",
        }
    }
}

/// Why outputs could not be written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {}", shown(path), crate::text::Escaped(reason))]
#[non_exhaustive]
pub struct OutputError {
    /// The file or folder that could not be written.
    pub path: PathBuf,
    /// Why.
    pub reason: String,
}

pub(crate) fn err(path: &Path, reason: impl Into<String>) -> OutputError {
    OutputError {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// A name that is safe as one folder or file name: 1 to 64 ASCII letters, digits, `_` or `-`.
pub fn is_identifier(name: &str) -> bool {
    (1..=crate::limits::MAX_NAME_CHARS).contains(&name.len()) && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

/// Checks that `OUT/<name>` may be (re)written with what `holds` says: absent, or a folder with
/// that kind's marker.
pub fn check_destination(dest: &Path, holds: Holds) -> Result<(), OutputError> {
    let marker = holds.marker();
    match std::fs::symlink_metadata(dest) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(err(dest, e.to_string())),
        Ok(m) if m.file_type().is_symlink() => Err(err(dest, "exists and is a link; it will not be replaced")),
        Ok(m) if !m.is_dir() => Err(err(dest, "exists and is not a folder; it will not be replaced")),
        Ok(_) if is_regular_file(&dest.join(holds.other().marker())) => Err(err(
            dest,
            format!(
                "holds {}, not {}; it will not be replaced: remove it or choose another --out",
                holds.other().what(),
                holds.what()
            ),
        )),
        Ok(_) if !is_regular_file(&dest.join(marker)) => Err(err(
            dest,
            format!("exists but was not written by passive-impedance (no {marker} in it); remove it or choose another --out"),
        )),
        Ok(_) => Ok(()),
    }
}

/// A staging folder for `OUT/<name>/`.
pub struct Staging {
    dir: Option<tempfile::TempDir>,
    dest: PathBuf,
    /// The folders this run created for `--out`, deepest first (removed again on failure).
    created: Vec<PathBuf>,
}

impl Staging {
    /// Prepares `OUT/<name>/`: checks the name and the destination first (so that a long run
    /// does not fail at its end), creates `--out` if needed, and a staging folder inside it.
    pub fn new(out: &Path, name: &str) -> Result<Self, OutputError> {
        if !is_identifier(name) {
            return Err(err(out, format!("'{}' is not a safe output name", crate::text::escape(name))));
        }
        let dest = out.join(name);
        check_destination(&dest, Holds::Run)?;
        let created = match std::fs::symlink_metadata(out) {
            Ok(m) if m.is_dir() || (m.file_type().is_symlink() && out.is_dir()) => Vec::new(),
            Ok(_) => return Err(err(out, "is not a folder")),
            Err(_) => {
                let missing: Vec<PathBuf> = out
                    .ancestors()
                    .take_while(|a| !a.as_os_str().is_empty() && !a.exists())
                    .map(Path::to_path_buf)
                    .collect();
                std::fs::create_dir_all(out).map_err(|e| err(out, format!("cannot create the folder: {e}")))?;
                missing
            }
        };
        let dir = tempfile::Builder::new()
            .prefix(".staging-")
            .tempdir_in(out)
            .map_err(|e| err(out, format!("cannot create a staging folder: {e}")))?;
        register(dir.path(), &created);
        Ok(Self {
            dir: Some(dir),
            dest,
            created,
        })
    }

    /// The staging folder to write into.
    pub fn path(&self) -> &Path {
        self.dir.as_ref().expect("not committed").path()
    }

    /// Writes the marker and moves the staging folder to `OUT/<name>/`, replacing an earlier
    /// output of this crate there.
    pub fn commit(mut self) -> Result<PathBuf, OutputError> {
        let dir = self.dir.take().expect("committed once");
        unregister(dir.path());
        std::fs::write(
            dir.path().join(MARKER),
            "written by passive-impedance; this folder is replaced by the next run\n",
        )
        .map_err(|e| err(dir.path(), e.to_string()))?;
        check_destination(&self.dest, Holds::Run)?;
        let out = self.dest.parent().expect("OUT/<name> has a parent");
        let old = if self.dest.exists() {
            let old = tempfile::Builder::new()
                .prefix(".replaced-")
                .tempdir_in(out)
                .map_err(|e| err(out, e.to_string()))?
                .keep();
            let old_dest = old.join("previous");
            std::fs::rename(&self.dest, &old_dest).map_err(|e| err(&self.dest, e.to_string()))?;
            Some(old)
        } else {
            None
        };
        let staged = dir.keep();
        std::fs::rename(&staged, &self.dest).map_err(|e| err(&self.dest, e.to_string()))?;
        if let Some(old) = old {
            let _ = std::fs::remove_dir_all(old);
        }
        self.created.clear();
        Ok(self.dest.clone())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        // Not committed: the staging folder goes with its TempDir, and the folders made for
        // `--out` (only if still empty).
        if let Some(d) = &self.dir {
            unregister(d.path());
        }
        drop(self.dir.take());
        for d in &self.created {
            let _ = std::fs::remove_dir(d);
        }
    }
}
