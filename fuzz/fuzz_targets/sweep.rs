//! Campaign inputs: a sweep file (RON) → `Campaign::load`, and a campaign folder's
//! `sweep.json` (input starting with `{`) → `merge_sweeps` into a temporary `--out`.
//!
//! The sweep file is written to `T/w/sweeps/fuzz.ron` of a scratch tree that holds copies of
//! the shipped scenes and robots at `T/w/scenes`, `T/w/robots`, `T/scenes` and `T/robots`, so
//! that the shipped sweeps' `../scenes/...` and `../../scenes/...` resolve. The campaign folder
//! is `T/campaign` (the marker, the fuzzed `sweep.json` and two real case files of a small
//! campaign), merged into `T/out`.
//!
//! Contract: an `Err` is one line; a loaded campaign's first and last cases are made without
//! panicking (their refusals one line); a merge writes nothing outside `T/out` (the rest of the
//! tree and the tree's parent are unchanged) and leaves no staging or temporary file in it.
#![no_main]

use libfuzzer_sys::fuzz_target;
use passive_impedance::{CAMPAIGN_MARKER, Campaign, merge_sweeps};
use passive_impedance_fuzz::{assert_one_line, crate_dir};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

struct Tree {
    /// The parent: holds only `root`.
    parent: tempfile::TempDir,
    root: PathBuf,
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

fn tree() -> &'static Tree {
    static T: OnceLock<Tree> = OnceLock::new();
    T.get_or_init(|| {
        let parent = tempfile::tempdir().unwrap();
        let root = parent.path().join("t");
        let src = crate_dir();
        for at in ["", "w"] {
            copy_dir(&src.join("scenes"), &root.join(at).join("scenes"));
            copy_dir(&src.join("robots"), &root.join(at).join("robots"));
        }
        std::fs::create_dir_all(root.join("w/sweeps")).unwrap();
        let campaign = root.join("campaign");
        std::fs::create_dir_all(campaign.join("cases")).unwrap();
        std::fs::write(
            campaign.join(CAMPAIGN_MARKER),
            "written by passive-impedance sweep; cases are resumed from it\n",
        )
        .unwrap();
        for f in ["0000000.json", "0000001.json"] {
            std::fs::copy(src.join("fuzz/fixtures/campaign/cases").join(f), campaign.join("cases").join(f)).unwrap();
        }
        Tree { parent, root }
    })
}

/// Every file and folder under `dir` (but `skip`) with its contents.
fn snapshot(dir: &Path, skip: &Path, into: &mut BTreeMap<PathBuf, Vec<u8>>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap()).collect();
    entries.sort_by_key(|e| e.path());
    for e in entries {
        let p = e.path();
        if p == skip {
            continue;
        }
        let t = std::fs::symlink_metadata(&p).unwrap().file_type();
        if t.is_dir() {
            into.insert(p.clone(), b"<dir>".to_vec());
            snapshot(&p, skip, into);
        } else if t.is_file() {
            into.insert(p.clone(), std::fs::read(&p).unwrap());
        } else {
            into.insert(p.clone(), format!("{t:?}").into_bytes());
        }
    }
}

fn leftovers(dir: &Path, found: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    for e in rd {
        let e = e.unwrap();
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with(".staging-") || name.starts_with(".tmp-") {
            found.push(e.path());
        }
        if e.file_type().unwrap().is_dir() {
            leftovers(&e.path(), found);
        }
    }
}

fn sweep_file(t: &Tree, data: &[u8]) {
    let path = t.root.join("w/sweeps/fuzz.ron");
    std::fs::write(&path, data).unwrap();
    match Campaign::load(&path) {
        Err(e) => {
            let text = e.to_string();
            assert_one_line("sweep error", &text);
            assert!(
                text.starts_with(&format!("{}:", e.file.display())),
                "the error does not start with its file: {text}"
            );
        }
        Ok(c) => {
            assert!(!c.scenes().is_empty(), "a campaign without a base scene");
            let n = c.len();
            for k in [0, n.saturating_sub(1)] {
                if k < n {
                    let case = c.case(k).expect("k < len");
                    assert_eq!(case.index, k);
                    if let Err(reason) = &case.scene {
                        assert_one_line("case refusal", reason);
                    }
                }
            }
        }
    }
}

fn campaign_folder(t: &Tree, data: &[u8]) {
    let campaign = t.root.join("campaign");
    let out = t.root.join("out");
    std::fs::write(campaign.join("sweep.json"), data).unwrap();
    if out.exists() {
        std::fs::remove_dir_all(&out).unwrap();
    }
    let mut before = BTreeMap::new();
    snapshot(t.parent.path(), &out, &mut before);
    let result = merge_sweeps(std::slice::from_ref(&campaign), &out);
    if let Err(e) = &result {
        assert_one_line("merge error", &e.to_string());
    }
    let mut after = BTreeMap::new();
    snapshot(t.parent.path(), &out, &mut after);
    if before != after {
        let changed: Vec<_> = before
            .keys()
            .chain(after.keys())
            .filter(|k| before.get(*k) != after.get(*k))
            .collect();
        panic!("the merge changed files outside --out: {changed:?} (result {result:?})");
    }
    let mut left = Vec::new();
    leftovers(&out, &mut left);
    assert!(left.is_empty(), "the merge left {left:?} (result {result:?})");
    if let Ok(r) = &result {
        assert!(r.dir.starts_with(&out), "merged into {} outside --out", r.dir.display());
        assert!(r.present <= r.cases);
    }
}

fuzz_target!(|data: &[u8]| {
    let t = tree();
    if data.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{') {
        campaign_folder(t, data);
    } else {
        sweep_file(t, data);
    }
});
