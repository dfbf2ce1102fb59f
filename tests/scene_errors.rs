//! Bad scenes: one test per error class. The message names the file, line and column and the
//! field, the CLI exits non-zero, and nothing is written to the output folder.

use std::path::{Path, PathBuf};
use std::process::Command;

fn good() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_experiment_1.ron")).unwrap()
}

/// Writes the scene into a temp folder, runs `passive-impedance run` on it with `--out` in the
/// same folder, and returns (stderr, exit ok, output folder exists).
fn run_cli(scene: &str) -> (String, bool, bool, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.ron");
    std::fs::write(&path, scene).unwrap();
    let out = dir.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
        .arg("run")
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    let exists = out.exists();
    (err, o.status.success(), exists, dir.keep())
}

fn expect_error(scene: &str, needles: &[&str]) -> String {
    let (err, ok, written, dir) = run_cli(scene);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(!ok, "the CLI accepted a bad scene");
    assert!(!written, "the CLI wrote into the output folder: {err}");
    assert_eq!(err.lines().count(), 1, "one-line error expected: {err}");
    for n in needles {
        assert!(err.contains(n), "'{n}' missing from: {err}");
    }
    err
}

fn line_of(scene: &str, needle: &str) -> usize {
    scene.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn syntax_error_names_line_and_column() {
    let s = good().replace("dt: 0.001,", "dt: 0.001,,");
    let line = line_of(&s, "dt: 0.001,,");
    expect_error(&s, &["bad.ron:", &format!(":{line}:")]);
}

#[test]
fn unknown_field_is_rejected() {
    let s = good().replace("drift_gain: 5.0,", "drift_gain: 5.0,\n            stifness: 3.0,");
    let line = line_of(&s, "stifness");
    expect_error(&s, &["bad.ron:", &format!(":{line}:"), "stifness"]);
}

#[test]
fn wrong_vector_length() {
    let s = good().replace(
        "initial: (q: [135.0, -90.0, -45.0, -45.0]),",
        "initial: (q: [135.0, -90.0, -45.0]),",
    );
    let line = line_of(&s, "initial: (q:");
    expect_error(&s, &[&format!("bad.ron:{line}:"), "initial.q", "has 3 entries", "4 joints"]);
}

#[test]
fn negative_stiffness() {
    let s = good().replace(
        "stiffness: (constant: Isotropic(20.0)),",
        "stiffness: (constant: Isotropic(-20.0)),",
    );
    let line = line_of(&s, "Isotropic(-20.0)");
    expect_error(
        &s,
        &[&format!("bad.ron:{line}:"), "controller.null_space.stiffness.constant", "negative"],
    );
}

#[test]
fn non_spd_damping() {
    let s = good().replace("damping: Isotropic(5.0),", "damping: Matrix([[1.0, 2.0], [2.0, 1.0]]),");
    let line = line_of(&s, "damping: Matrix");
    expect_error(
        &s,
        &[&format!("bad.ron:{line}:"), "controller.primary.damping", "not positive definite"],
    );
}

#[test]
fn initial_tank_below_s_min() {
    let s = good().replace("initial: 20.0,", "initial: 0.05,");
    let line = line_of(&s, "initial: 0.05");
    expect_error(&s, &[&format!("bad.ron:{line}:"), "controller.tank.initial", "below s_min"]);
}

#[test]
fn variant_override_is_located_in_its_variant() {
    let s = good().replace(
        r#"(name: "1b", label: "1b: tank, no refill", tank: (kappa: (0.0, 0.0))),"#,
        r#"(name: "1b", label: "1b", tank: (kappa: (0.0, 1.5))),"#,
    );
    let line = line_of(&s, "kappa: (0.0, 1.5)");
    expect_error(&s, &[&format!("bad.ron:{line}:"), "variants[1].tank.kappa", "not in [0, 1]"]);
}

#[test]
fn missing_urdf() {
    let s = good().replace(
        r#"robot: Builtin("planar_4r"),"#,
        r#"robot: Urdf(path: "no/such/robot.urdf", tip: "ee"),"#,
    );
    expect_error(&s, &["bad.ron", "no/such/robot.urdf", "cannot read"]);
}

#[test]
fn missing_scene_file() {
    let o = Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
        .args(["run", "/no/such/scene.ron"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("/no/such/scene.ron"));
}

#[test]
fn model_subcommand_rejects_bad_state() {
    let o = Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
        .args(["model", "planar_4r", "--q", "1,2,NaN,3"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("q[2] is NaN"));
}

#[test]
fn model_subcommand_json_matches_the_library() {
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/panda_arm.urdf");
    let o = Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
        .arg("model")
        .arg(&urdf)
        .args([
            "--tip",
            "panda_hand_tcp",
            "--json",
            "--q=0.1,-0.2,0.3,-1.4,0.5,1.6,0.7",
            "--qd=0.1,0.1,0.1,0.1,0.1,0.1,0.1",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in ["M", "C", "g", "nle", "ee_pos", "ee_rot", "J", "Jdot_qd"] {
        assert!(v.get(key).is_some(), "{key} missing");
    }
    let model = passive_impedance::RobotModel::from_urdf_file(&urdf, "panda_hand_tcp").unwrap();
    let mut d = passive_impedance::Data::new(&model);
    let q = [0.1, -0.2, 0.3, -1.4, 0.5, 1.6, 0.7];
    let m = passive_impedance::dynamics::mass_matrix(&model, &mut d, &q).unwrap();
    assert_eq!(v["M"][2][5].as_f64().unwrap(), m[(2, 5)]);
    assert_eq!(v["J"].as_array().unwrap().len(), 6);
}

/// Runs the CLI on scene text; returns the one error line (asserting exit 1 and one line).
fn one_line_error(scene: &str) -> String {
    let (err, ok, written, dir) = run_cli(scene);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(!ok && !written, "{err}");
    assert_eq!(err.lines().count(), 1, "{err:?}");
    err.trim_end().to_string()
}

/// The location comes from the parser: `dt:` in a comment and in a description before the
/// real field do not move it.
#[test]
fn text_that_looks_like_a_field_does_not_move_the_location() {
    let s = good()
        .replace("Scene(", "// dt: this comment mentions dt: twice\nScene(")
        .replace(r#"description: ""#, r#"description: "dt: not the field, "#)
        .replace("dt: 0.001,", "dt: -1.0,");
    let line = line_of(&s, "dt: -1.0");
    let err = one_line_error(&s);
    assert!(err.contains(&format!("bad.ron:{line}:5: dt: ")), "{err}");
}

/// Columns count characters, not bytes: a line with multi-byte characters before the field.
#[test]
fn columns_count_characters() {
    let s = good().replace("    dt: 0.001,", "    /* ü ü ü */ dt: 0.0,");
    let line = line_of(&s, "dt: 0.0,");
    let text = s.lines().nth(line - 1).unwrap();
    let col = text[..text.find("dt:").unwrap()].chars().count() + 1;
    let err = one_line_error(&s);
    assert!(err.contains(&format!("bad.ron:{line}:{col}: dt: ")), "{err}");
}

/// Strings echoed in errors are escaped: a newline or an escape sequence in a name stays one
/// line of visible text.
#[test]
fn echoed_strings_are_escaped() {
    let s = good().replace(r#"(name: "1a""#, r#"(name: "a\nb\u{1b}[31m""#);
    let err = one_line_error(&s);
    assert!(err.contains(r"'a\nb\u{1b}[31m'"), "{err}");
    assert!(!err.chars().any(|c| c.is_control()), "{err:?}");
}

/// A URDF problem in a scene names the scene's robot field and the URDF with its element.
#[test]
fn urdf_problems_name_the_scene_field_and_the_urdf_element() {
    let dir = tempfile::tempdir().unwrap();
    let urdf = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/planar_4r.urdf"))
        .unwrap()
        .replacen(r#"velocity="20""#, r#"velocity="-1""#, 1);
    std::fs::write(dir.path().join("arm.urdf"), &urdf).unwrap();
    let scene = good().replace(r#"robot: Builtin("planar_4r"),"#, r#"robot: Urdf(path: "arm.urdf", tip: "ee"),"#);
    let path = dir.path().join("bad.ron");
    std::fs::write(&path, &scene).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
        .arg("run")
        .arg(&path)
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let scene_line = line_of(&scene, "robot: Urdf");
    let urdf_line = line_of(&urdf, r#"<joint name="joint1""#);
    assert!(err.contains(&format!("bad.ron:{scene_line}:5: robot: ")), "{err}");
    assert!(err.contains(&format!("arm.urdf:{urdf_line}:3: joint 'joint1': limit: ")), "{err}");
}

/// `model --json` refuses a state whose dynamics overflow rather than print `null`.
#[test]
fn model_json_refuses_overflowing_numbers() {
    let o = Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
        .args(["model", "planar_4r", "--qd", "1e200,1e200,0,0", "--json"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("not finite") && o.stdout.is_empty(), "{err}");
}
