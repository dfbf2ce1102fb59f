//! Run-time faults end a run with one line naming the scene, the variant, the time and what
//! failed, and write nothing (or, with --keep-partial, the logs up to the fault marked PARTIAL);
//! an existing output folder is replaced only if this program wrote it.

mod common;
use common::hostile::*;

/// push.ron with a 100 kN shove on the elbow at t = 1 s: the arm is flung beyond any speed the
/// controller accepts as a measurement.
fn diverging_scene() -> String {
    shipped("push.ron")
        .replacen("peak: 25.0", "peak: 100000.0", 1)
        .replacen("duration: 6.0,", "duration: 1.5,", 1)
}

#[test]
fn divergence_is_a_fault_naming_scene_variant_and_time_and_writes_nothing() {
    let tree = Tree::new();
    let o = tree.run(diverging_scene().as_bytes(), &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    let line = err.trim_end();
    let prefix = format!("{}: scene 'push', variant 'refill', t = ", tree.scene().display());
    assert!(line.starts_with(&prefix), "{line}");
    let t: f64 = line[prefix.len()..].split(' ').next().unwrap().parse().unwrap();
    assert!((1.0..1.5).contains(&t), "fault at t = {t}: {line}");
    assert!(line.contains("diverged"), "{line}");
    tree.assert_untouched("diverging");
}

#[test]
fn keep_partial_writes_the_logs_up_to_the_fault_marked_as_such() {
    let tree = Tree::new();
    let o = tree.run(diverging_scene().as_bytes(), &["--keep-partial"]);
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    let dir = tree.out().join("push");
    let partial = std::fs::read_to_string(dir.join("PARTIAL")).unwrap();
    assert!(partial.contains("diverged"), "{partial}");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert!(summary["fault"].as_str().unwrap().contains("variant 'refill'"));
    let csv = std::fs::read_to_string(dir.join("refill.csv")).unwrap();
    let rows = csv.lines().count() - 1;
    assert!((1000..1500).contains(&rows), "{rows} rows up to the fault");
    assert!(std::fs::read_to_string(tree.work().join("out/unrelated/keep.txt")).is_ok());
}

/// A reference-engine scene whose RK4 step is far too long for its gains diverges too.
#[test]
fn reference_engine_divergence_is_reported_as_divergence() {
    let tree = Tree::new();
    let scene = shipped("paper_experiment_1.ron")
        .replacen("dt: 0.001,", "dt: 0.1,", 1)
        .replacen(
            "stiffness: (constant: Isotropic(100.0))",
            "stiffness: (constant: Isotropic(1e6))",
            1,
        )
        .replacen("duration: 3.0,", "duration: 100.0,", 1);
    let o = tree.run(scene.as_bytes(), &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("scene 'paper_experiment_1', variant '1a'") && err.contains("diverged"),
        "{err}"
    );
    tree.assert_untouched("reference divergence");
}

fn short_scene() -> String {
    shipped("paper_experiment_1.ron").replacen("duration: 3.0,", "duration: 0.01,", 1)
}

#[test]
fn an_earlier_output_is_replaced_but_a_foreign_folder_is_not() {
    let tree = Tree::new();
    let dest = tree.out().join("paper_experiment_1");
    let o = tree.run(short_scene().as_bytes(), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dest.join(".passive-impedance-output").is_file() && dest.join("1a.csv").is_file());
    std::fs::write(dest.join("stale.txt"), "from the first run").unwrap();
    // A second run replaces its own earlier output (and nothing is left of it).
    let o = tree.run(short_scene().as_bytes(), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!dest.join("stale.txt").exists() && dest.join("1a.csv").is_file());
    let entries: Vec<String> = std::fs::read_dir(tree.out())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(entries.len(), 2, "staging or replaced folders left behind: {entries:?}");
    // A folder of the same name that this program did not write is refused, untouched.
    std::fs::remove_dir_all(&dest).unwrap();
    std::fs::create_dir_all(&dest).unwrap();
    std::fs::write(dest.join("thesis.tex"), "precious").unwrap();
    let o = tree.run(short_scene().as_bytes(), &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1);
    assert!(err.contains("was not written by passive-impedance"), "{err}");
    assert_eq!(std::fs::read_to_string(dest.join("thesis.tex")).unwrap(), "precious");
    assert_eq!(std::fs::read_dir(&dest).unwrap().count(), 1);
}

#[cfg(unix)]
#[test]
fn a_link_in_place_of_the_output_folder_is_refused() {
    let tree = Tree::new();
    let elsewhere = tree.root.path().join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    std::fs::write(elsewhere.join(".passive-impedance-output"), "forged marker").unwrap();
    std::fs::write(elsewhere.join("data.txt"), "keep").unwrap();
    std::os::unix::fs::symlink(&elsewhere, tree.out().join("paper_experiment_1")).unwrap();
    let o = tree.run(short_scene().as_bytes(), &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("is a link"));
    assert_eq!(std::fs::read_to_string(elsewhere.join("data.txt")).unwrap(), "keep");
}

#[test]
fn an_out_that_is_a_file_is_refused_and_kept() {
    let tree = Tree::new();
    let file = tree.work().join("not_a_folder");
    std::fs::write(&file, "data").unwrap();
    std::fs::write(tree.scene(), short_scene()).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
        .arg("run")
        .arg(tree.scene())
        .arg("--out")
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(String::from_utf8_lossy(&o.stderr).lines().count(), 1);
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "data");
}

#[test]
fn a_missing_out_is_created_and_removed_again_when_the_run_fails() {
    let tree = Tree::new();
    let out = tree.work().join("new/deeper/out");
    std::fs::write(tree.scene(), diverging_scene()).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
        .arg("run")
        .arg(tree.scene())
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(!tree.work().join("new").exists(), "the folders made for --out were left behind");
}
