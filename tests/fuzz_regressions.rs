//! Issue 16: the crashes the fuzz targets (fuzz/, `scripts/fuzz.sh`) found, minimized, each
//! reproduced through the public API with the contract the target checks. The inputs are also
//! seeds of their target (fuzz/corpus/<target>/regression-*).
#![cfg(feature = "sweep")]

use passive_impedance::{CAMPAIGN_MARKER, merge_sweeps};
use std::path::Path;

/// A campaign folder whose `sweep.json` is `json`, merged into a temporary `--out`: the error.
fn merge_with_sweep_json(json: &str) -> String {
    let root = tempfile::tempdir().unwrap();
    let campaign = root.path().join("campaign");
    std::fs::create_dir_all(campaign.join("cases")).unwrap();
    std::fs::write(campaign.join(CAMPAIGN_MARKER), "written by passive-impedance sweep\n").unwrap();
    std::fs::write(campaign.join("sweep.json"), json).unwrap();
    let out = root.path().join("out");
    let e = merge_sweeps(std::slice::from_ref(&campaign), &out).expect_err("a sweep.json with an unknown field or bad syntax is refused");
    let text = e.to_string();
    assert!(text.starts_with(&campaign.join("sweep.json").display().to_string()), "{text}");
    assert!(!Path::new(&out).join("tiny_campaign").exists(), "nothing merged");
    text
}

/// fuzz target `sweep`, crash-f32171929ff7e9683769fe62232268a2ca2224a5 (minimized by `cargo fuzz
/// tmin` to the 5 bytes `{"\n"`, fuzz/corpus/sweep/regression-sweep-json-key-newline.json): a
/// `sweep.json` key with a newline. serde_json's "unknown field" message quotes the key
/// verbatim, and `read_identity` (src/sweep/run.rs) put it in the `OutputError` unescaped, so
/// the error was two lines (a key with an escape sequence would reach the terminal too).
#[test]
fn a_sweep_json_key_with_a_newline_is_refused_in_one_line() {
    for json in [
        r#"{"\n""#,
        r#"{"name": "tiny_campaign", "id": "3a941855919f9c33", "ca\nseed", "kappa"]}"#,
    ] {
        let text = merge_with_sweep_json(json);
        assert!(!text.contains('\n') && !text.contains('\r'), "the error is not one line: {text:?}");
    }
}

/// The same through a terminal escape sequence in the key.
#[test]
fn a_sweep_json_key_with_an_escape_sequence_is_refused_without_it() {
    let text = merge_with_sweep_json(r#"{"\u001b[2Jname": "x"}"#);
    assert!(!text.contains('\u{1b}'), "the error carries a raw escape sequence: {text:?}");
}
