//! The harness of the hostile-input tests: a scratch tree with sentinels, the CLI run on a
//! case, and the checks every refused input must pass.
//!
//! ```text
//! root/above.txt          sentinel above --out
//! root/robots/            the shipped URDFs (scenes refer to ../robots/...)
//! root/work/beside.txt    sentinel beside --out
//! root/work/scene.ron     the case
//! root/work/out/unrelated/keep.txt
//! ```

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn manifest() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

pub fn shipped(name: &str) -> String {
    std::fs::read_to_string(manifest().join("scenes").join(name)).unwrap()
}

/// A scratch tree for one case.
pub struct Tree {
    pub root: tempfile::TempDir,
}

impl Tree {
    pub fn new() -> Self {
        let root = tempfile::tempdir().unwrap();
        let r = root.path();
        std::fs::write(r.join("above.txt"), "above").unwrap();
        std::fs::create_dir_all(r.join("robots")).unwrap();
        for f in ["panda_arm.urdf", "planar_4r.urdf"] {
            std::fs::copy(manifest().join("robots").join(f), r.join("robots").join(f)).unwrap();
        }
        std::fs::create_dir_all(r.join("work/out/unrelated")).unwrap();
        std::fs::write(r.join("work/beside.txt"), "beside").unwrap();
        std::fs::write(r.join("work/out/unrelated/keep.txt"), "keep").unwrap();
        Tree { root }
    }
    pub fn work(&self) -> PathBuf {
        self.root.path().join("work")
    }
    pub fn out(&self) -> PathBuf {
        self.work().join("out")
    }
    pub fn scene(&self) -> PathBuf {
        self.work().join("scene.ron")
    }

    /// Writes the scene (bytes, so that invalid UTF-8 can be written) and runs `run` on it.
    pub fn run(&self, scene: &[u8], extra: &[&str]) -> Output {
        std::fs::write(self.scene(), scene).unwrap();
        Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
            .arg("run")
            .arg(self.scene())
            .arg("--out")
            .arg(self.out())
            .args(extra)
            .output()
            .unwrap()
    }

    /// The sentinels and the unrelated folder are untouched, and nothing else is in --out.
    pub fn assert_untouched(&self, case: &str) {
        let r = self.root.path();
        assert_eq!(
            std::fs::read_to_string(r.join("above.txt")).unwrap(),
            "above",
            "{case}: sentinel above --out"
        );
        assert_eq!(
            std::fs::read_to_string(r.join("work/beside.txt")).unwrap(),
            "beside",
            "{case}: sentinel beside --out"
        );
        assert_eq!(
            std::fs::read_to_string(r.join("work/out/unrelated/keep.txt")).unwrap(),
            "keep",
            "{case}: unrelated folder"
        );
        let entries: Vec<String> = std::fs::read_dir(self.out())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(entries, vec!["unrelated".to_string()], "{case}: something was created in --out");
    }
}

/// The one line of a refused input, parsed: `FILE:LINE:COLUMN: FIELD: reason`.
pub struct Located {
    pub line: usize,
    pub column: usize,
    pub field: String,
    pub reason: String,
}

/// Checks that the run was refused with exit status 1 and exactly one line of visible text
/// that starts with `file:LINE:COLUMN: `, and parses it.
pub fn refused(case: &str, o: &Output, file: &Path) -> Located {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "{case}: exit status {:?}, stderr: {err}", o.status.code());
    assert!(
        err.ends_with('\n') && err.lines().count() == 1,
        "{case}: not exactly one line: {err:?}"
    );
    let line = err.trim_end_matches('\n');
    assert!(!line.chars().any(|c| c.is_control()), "{case}: control character in {line:?}");
    let prefix = format!("{}:", file.display());
    let rest = line
        .strip_prefix(&prefix)
        .unwrap_or_else(|| panic!("{case}: '{line}' does not start with {prefix}"));
    let mut parts = rest.splitn(3, ':');
    let l: usize = parts
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|_| panic!("{case}: no line number in '{line}'"));
    let c: usize = parts
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|_| panic!("{case}: no column in '{line}'"));
    let tail = parts.next().unwrap().trim_start();
    let (field, reason) = tail
        .split_once(": ")
        .unwrap_or_else(|| panic!("{case}: no 'FIELD: reason' in '{line}'"));
    assert!(l >= 1 && c >= 1);
    Located {
        line: l,
        column: c,
        field: field.to_string(),
        reason: reason.to_string(),
    }
}

/// The 1-based line of the first occurrence of `needle`.
pub fn line_of(text: &str, needle: &str) -> usize {
    text[..text.find(needle).unwrap_or_else(|| panic!("'{needle}' not in the scene"))]
        .matches('\n')
        .count()
        + 1
}
