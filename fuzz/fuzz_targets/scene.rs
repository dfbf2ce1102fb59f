//! RON text → `Scene::load_str` (its parsing and validation against the robot); bytes that are
//! not UTF-8 go through `Scene::load` from a file, as the command line reads them.
//!
//! Contract: an `Err` is one line, `FILE:LINE:COLUMN: FIELD: reason`, with the location inside
//! the text; an `Ok` scene has finite numbers (q0, q̇0, dt, duration, pushes), at least one
//! step and one variant, and every variant's controller builds and evaluates at the initial
//! state with finite diagnostics.
#![no_main]

use libfuzzer_sys::fuzz_target;
use passive_impedance::prelude::*;
use passive_impedance::{FlowScales, SceneError};
use passive_impedance_fuzz::{assert_one_line, crate_dir};
use std::path::PathBuf;
use std::sync::OnceLock;

/// The scene's path: in the shipped scenes/ folder, so that `../robots/...` resolves (nothing
/// is written there: `load_str` only reads).
fn scene_path() -> &'static PathBuf {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| crate_dir().canonicalize().unwrap().join("scenes").join("fuzz_input.ron"))
}

/// A scratch file for input that is not UTF-8 (read back by `Scene::load`).
fn scratch() -> &'static PathBuf {
    static D: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &D.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("scene.ron");
        (d, p)
    })
    .1
}

fn check_error(e: &SceneError, path: &std::path::Path, src: &str) {
    let text = e.to_string();
    assert_one_line("scene error", &text);
    let prefix = format!("{}:", path.display());
    assert!(text.starts_with(&prefix), "the error does not start with the file: {text}");
    let rest = &text[prefix.len()..];
    let mut parts = rest.splitn(3, ':');
    let line: usize = parts.next().unwrap().parse().unwrap_or_else(|_| panic!("no LINE in {text}"));
    let column: usize = parts.next().unwrap().parse().unwrap_or_else(|_| panic!("no COLUMN in {text}"));
    assert!(
        parts.next().is_some_and(|r| r.starts_with(' ')),
        "no ': ' after the location: {text}"
    );
    assert_eq!((line, column), (e.at.line, e.at.column), "{text}");
    let lines = src.split('\n').count();
    assert!(
        line >= 1 && column >= 1 && line <= lines.max(1),
        "location {line}:{column} outside the text ({lines} lines): {text}"
    );
    if line <= lines {
        let chars = src.split('\n').nth(line - 1).map_or(0, |l| l.chars().count());
        assert!(
            column <= chars + 1,
            "column {column} beyond line {line} ({chars} characters): {text}"
        );
    }
}

fn check_ok(s: &LoadedScene) {
    let finite = |what: &str, v: &[f64]| assert!(v.iter().all(|x| x.is_finite()), "{what} not finite: {v:?}");
    finite("q0", &s.q0);
    finite("qd0", &s.qd0);
    assert_eq!((s.q0.len(), s.qd0.len()), (s.model.nq(), s.model.nq()));
    assert!(s.scene.dt.is_finite() && s.scene.dt > 0.0, "dt {}", s.scene.dt);
    assert!(
        s.scene.duration.is_finite() && s.scene.duration >= 0.0,
        "duration {}",
        s.scene.duration
    );
    assert!(s.steps >= 1, "no step");
    assert!(!s.variants.is_empty(), "no variant");
    for p in &s.pushes {
        finite("push", &[p.peak, p.onset, p.duration]);
        finite("push point", p.point.as_slice());
        finite("push direction", p.direction.as_slice());
        assert!(p.body < s.model.bodies().len(), "push on body {}", p.body);
    }
    for v in &s.variants {
        let mut c = Controller::new(s.model.clone(), v.params.clone(), &s.q0)
            .unwrap_or_else(|e| panic!("variant {}: a loaded scene's controller is refused: {e}", v.name));
        let state = c.state().clone();
        let d = c
            .evaluate(0.0, &s.q0, &s.qd0, &state, FlowScales::ONE)
            .unwrap_or_else(|e| panic!("variant {}: a loaded scene's controller cannot evaluate its start: {e}", v.name));
        assert!(d.all_finite(), "variant {}: {:?}", v.name, d.first_non_finite());
    }
}

fuzz_target!(|data: &[u8]| {
    match std::str::from_utf8(data) {
        Ok(src) => {
            let path = scene_path();
            match Scene::load_str(src, path) {
                Ok(s) => check_ok(&s),
                Err(e) => check_error(&e, path, src),
            }
        }
        Err(_) => {
            let path = scratch();
            std::fs::write(path, data).unwrap();
            match Scene::load(path) {
                Ok(_) => panic!("a scene that is not UTF-8 was loaded"),
                Err(e) => {
                    check_error(&e, path, "");
                    assert_eq!((e.at.line, e.at.column), (1, 1));
                }
            }
        }
    }
});
