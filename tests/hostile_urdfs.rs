//! Malformed URDFs, through a scene and through `passive-impedance model`: each is refused with
//! exit status 1 and one line; through a scene the line is located at the scene's `robot` field
//! and names the URDF file with the line and column of the offending element. Nothing is
//! created in `--out`. Also: a URDF with 20,000 fixed links off the chain loads (no recursion).

mod common;
use common::hostile::*;
use std::process::Command;

fn base_urdf() -> String {
    std::fs::read_to_string(manifest().join("robots/planar_4r.urdf")).unwrap()
}

fn scene_for(tip: &str) -> String {
    shipped("paper_experiment_1.ron").replace(
        r#"robot: Builtin("planar_4r"),"#,
        &format!(r#"robot: Urdf(path: "robot.urdf", tip: "{tip}", gravity: (0.0, -9.81, 0.0)),"#),
    )
}

const LIMIT1: &str = r#"<limit lower="-6.2832" upper="6.2832" effort="200" velocity="20"/>"#;
const INERTIA1: &str = r#"<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>"#;
const JOINT1_OPEN: &str = r#"<joint name="joint1" type="revolute">"#;

/// A URDF case: the file's text (None: no file), the scene's tip, what the reason must say.
struct Case {
    id: &'static str,
    urdf: Option<String>,
    tip: &'static str,
    says: &'static str,
}

fn edit(from: &str, to: &str) -> String {
    let u = base_urdf();
    assert!(u.contains(from), "the URDF has no '{from}'");
    u.replacen(from, to, 1)
}

fn nested(depth: usize) -> String {
    let mut u = String::from(r#"<robot name="deep"><link name="a">"#);
    for _ in 0..depth {
        u.push_str("<x>");
    }
    for _ in 0..depth {
        u.push_str("</x>");
    }
    u.push_str("</link></robot>");
    u
}

fn many_dof(n: usize) -> String {
    let mut u = String::from(r#"<robot name="long"><link name="l0"/>"#);
    for i in 1..=n {
        u.push_str(&format!(
            r#"<joint name="j{i}" type="revolute"><parent link="l{}"/><child link="l{i}"/><origin xyz="0.1 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint><link name="l{i}"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>"#,
            i - 1
        ));
    }
    u.push_str("</robot>");
    u
}

fn cases() -> Vec<Case> {
    let c = |id, urdf: String, says| Case {
        id,
        urdf: Some(urdf),
        tip: "ee",
        says,
    };
    let massless = base_urdf().replace(r#"<mass value="0.5"/>"#, r#"<mass value="0"/>"#);
    vec![
        Case {
            id: "missing-file",
            urdf: None,
            tip: "ee",
            says: "cannot read",
        },
        c("empty-file", String::new(), "no <robot>"),
        c("not-xml", "this is not XML at all".into(), "no <robot>"),
        c("not-a-urdf", "<html><body/></html>".into(), "root element is <html>"),
        c("unclosed", r#"<robot name="r"><link name="a">"#.into(), "not closed"),
        c(
            "mismatched-end",
            r#"<robot name="r"><link name="a"></joint></robot>"#.into(),
            "malformed XML",
        ),
        c(
            "dtd-entities",
            format!(
                "<?xml version=\"1.0\"?><!DOCTYPE r [<!ENTITY a \"aaaa\"><!ENTITY b \"&a;&a;&a;\">]>{}",
                base_urdf().replace("<?xml version=\"1.0\"?>", "")
            ),
            "DTD",
        ),
        c("nested-20000", nested(20_000), "nested deeper than"),
        c(
            "unknown-entity",
            edit(r#"<robot name="planar_4r">"#, r#"<robot name="planar_4r">&boom;"#),
            "unknown entity",
        ),
        c(
            "duplicate-link",
            edit(r#"<link name="link2">"#, r#"<link name="link1">"#),
            "used by another link",
        ),
        c(
            "duplicate-joint",
            edit(r#"<joint name="joint2""#, r#"<joint name="joint1""#),
            "used by another joint",
        ),
        c("revolute-without-limit", edit(LIMIT1, ""), "must have a <limit>"),
        c(
            "prismatic-without-limit",
            edit(JOINT1_OPEN, r#"<joint name="joint1" type="prismatic">"#).replacen(LIMIT1, "", 1),
            "must have a <limit>",
        ),
        c("negative-velocity", edit(r#"velocity="20""#, r#"velocity="-20""#), "must be ≥ 0"),
        c("negative-effort", edit(r#"effort="200""#, r#"effort="-1""#), "must be ≥ 0"),
        c(
            "lower-above-upper",
            edit(r#"lower="-6.2832" upper="6.2832""#, r#"lower="1" upper="-1""#),
            "lower 1 is above upper -1",
        ),
        c(
            "mimic",
            edit(LIMIT1, &format!(r#"{LIMIT1}<mimic joint="joint2" multiplier="1" offset="0"/>"#)),
            "<mimic>",
        ),
        c(
            "inertia-not-pd",
            edit(INERTIA1, r#"<inertia ixx="-1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>"#),
            "not positive definite",
        ),
        c(
            "inertia-singular",
            edit(INERTIA1, r#"<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="0"/>"#),
            "not positive definite",
        ),
        c(
            "inertia-triangle",
            edit(INERTIA1, r#"<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="5"/>"#),
            "triangle inequality",
        ),
        c(
            "mass-nan",
            edit(r#"<mass value="0.5"/>"#, r#"<mass value="NaN"/>"#),
            "not a finite number",
        ),
        c(
            "mass-negative",
            edit(r#"<mass value="0.5"/>"#, r#"<mass value="-0.5"/>"#),
            "finite mass ≥ 0",
        ),
        c(
            "origin-nan",
            edit(r#"<origin xyz="0.5 0 0" rpy="0 0 0"/>"#, r#"<origin xyz="0.5 NaN 0" rpy="0 0 0"/>"#),
            "not a finite number",
        ),
        c(
            "rpy-inf",
            edit(r#"<origin xyz="0.5 0 0" rpy="0 0 0"/>"#, r#"<origin xyz="0.5 0 0" rpy="0 inf 0"/>"#),
            "not a finite number",
        ),
        c(
            "axis-zero",
            edit(r#"<axis xyz="0 0 1"/>"#, r#"<axis xyz="0 0 0"/>"#),
            "not a direction",
        ),
        c(
            "axis-nan",
            edit(r#"<axis xyz="0 0 1"/>"#, r#"<axis xyz="0 NaN 1"/>"#),
            "not a finite number",
        ),
        c(
            "not-a-number",
            edit(r#"<axis xyz="0 0 1"/>"#, r#"<axis xyz="0 zero 1"/>"#),
            "not a number",
        ),
        Case {
            id: "unknown-tip",
            urdf: Some(base_urdf()),
            tip: "hand",
            says: "unknown tip frame 'hand'",
        },
        c(
            "missing-link",
            edit(r#"<child link="link2"/>"#, r#"<child link="link9"/>"#),
            "not defined",
        ),
        c(
            "child-of-two",
            edit(r#"<child link="link3"/>"#, r#"<child link="link2"/>"#),
            "child of two joints",
        ),
        c(
            "two-roots",
            edit(
                r#"<parent link="link1"/><child link="link2"/>"#,
                r#"<parent link="base"/><child link="link2"/>"#,
            )
            .replacen(r#"<link name="base"/>"#, r#"<link name="base"/><link name="stray"/>"#, 1),
            "root links",
        ),
        c(
            "cycle",
            edit(
                r#"<parent link="base"/><child link="link1"/>"#,
                r#"<parent link="ee"/><child link="link1"/>"#,
            )
            .replacen(r#"<link name="base"/>"#, "", 1),
            "cycle",
        ),
        c(
            "floating-on-chain",
            edit(JOINT1_OPEN, r#"<joint name="joint1" type="floating">"#),
            "type 'floating' is not supported",
        ),
        Case {
            id: "only-fixed",
            urdf: Some(many_dof(1).replace(r#"type="revolute""#, r#"type="fixed""#)),
            tip: "l1",
            says: "no moving joint",
        },
        c("massless", massless, "not positive definite"),
        c(
            "joint-name-comma",
            edit(r#"<joint name="joint2""#, r#"<joint name="joint,2""#).replacen(r#"name="joint2""#, r#"name="joint,2""#, 1),
            "names CSV columns",
        ),
        Case {
            id: "too-many-dof",
            urdf: Some(many_dof(40)),
            tip: "l40",
            says: "at most 32",
        },
        c(
            "too-large",
            format!("<robot name=\"big\"><!-- {} --></robot>", "x".repeat(17 << 20)),
            "more than the",
        ),
    ]
}

#[test]
fn every_malformed_urdf_is_refused_through_a_scene_and_through_model() {
    let cases = cases();
    assert!(cases.len() >= 30, "{} cases", cases.len());
    let tree = Tree::new();
    let urdf = tree.work().join("robot.urdf");
    let mut failures = Vec::new();
    for c in &cases {
        let started = std::time::Instant::now();
        let _ = std::fs::remove_file(&urdf);
        if let Some(text) = &c.urdf {
            std::fs::write(&urdf, text).unwrap();
        }
        let scene = scene_for(c.tip);
        let o = tree.run(scene.as_bytes(), &[]);
        let m = Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
            .arg("model")
            .arg(&urdf)
            .args(["--tip", c.tip])
            .output()
            .unwrap();
        let r = std::panic::catch_unwind(|| {
            let loc = refused(c.id, &o, &tree.scene());
            assert_eq!(loc.field, "robot", "{}: {}", c.id, loc.reason);
            assert_eq!(loc.line, line_of(&scene, "robot: Urdf"), "{}", c.id);
            assert!(loc.reason.contains(c.says), "{}: '{}' does not say '{}'", c.id, loc.reason, c.says);
            let shown = urdf.display().to_string();
            assert!(loc.reason.contains(&shown), "{}: the URDF file is not named: {}", c.id, loc.reason);
            if c.urdf.is_some() && !["too-large", "massless"].contains(&c.id) {
                // The element's line and column in the URDF.
                let after = &loc.reason[loc.reason.find(&shown).unwrap() + shown.len()..];
                let mut parts = after.trim_start_matches(':').splitn(3, ':');
                let (l, col) = (parts.next().unwrap(), parts.next().unwrap_or(""));
                assert!(
                    l.parse::<usize>().is_ok() && col.parse::<usize>().is_ok(),
                    "{}: no URDF line:column in {}",
                    c.id,
                    loc.reason
                );
            }
            tree.assert_untouched(c.id);
            // `model` on the same file (a massless robot is a valid model to print).
            if c.id == "massless" {
                return;
            }
            let err = String::from_utf8_lossy(&m.stderr);
            assert_eq!(m.status.code(), Some(1), "{}: model exit {:?}: {err}", c.id, m.status.code());
            assert_eq!(err.lines().count(), 1, "{}: model: {err:?}", c.id);
            assert!(err.starts_with(&shown), "{}: model: {err}", c.id);
        });
        if let Err(e) = r {
            failures.push(e.downcast_ref::<String>().cloned().unwrap_or_else(|| c.id.to_string()));
        }
        eprintln!("{}: {:.3} s", c.id, started.elapsed().as_secs_f64());
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// 20,000 fixed links hanging off the chain: merged into their body without recursion.
#[test]
fn twenty_thousand_fixed_links_off_the_chain_load() {
    let mut u = base_urdf();
    let mut extra = String::new();
    for i in 0..20_000 {
        let parent = if i == 0 { "link2".to_string() } else { format!("f{}", i - 1) };
        extra.push_str(&format!(
            r#"<joint name="fj{i}" type="fixed"><parent link="{parent}"/><child link="f{i}"/><origin xyz="0.001 0 0"/></joint><link name="f{i}"/>"#
        ));
    }
    u = u.replace("</robot>", &format!("{extra}</robot>"));
    let m = passive_impedance::RobotModel::from_urdf_str(&u, "ee", "big.urdf").unwrap();
    assert_eq!(m.nq(), 4);
    assert_eq!(m.frames().len(), 6 + 20_000);
}
