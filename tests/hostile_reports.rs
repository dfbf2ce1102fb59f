//! Hostile inputs to the reports and the model, called from code: the paper's claims on logs
//! that measure nothing, summaries of series with NaN in them, robot models whose names would
//! break the CSV header or the MJCF, and MJCF worlds with numbers that are not a world. Each
//! test states its contract: no panic, a refusal that names the field, or a NaN that is not
//! hidden.

use nalgebra::{Isometry3, Vector3};
use passive_impedance::{
    ArmParams, Frame, Inertia, Joint, MjcfWorld, ModelError, MujocoIntegrator, Obstacle, ObstacleShape, RobotModel, RunFeatures, RunInfo,
    Sample, SceneRun, SummaryBuilder, VariantLog, arm_mjcf, max_rise, paper_claims,
};

// ------------------------------------------------------------------------------------------
// A: the paper's claims
// ------------------------------------------------------------------------------------------

const S_MIN: f64 = 0.0;
const S_MAX: f64 = 10.0;

/// A log of `n` samples of a quiet, passive run (tank at 1 J, S_o constant at 1 J), each then
/// edited by `edit(k, sample)`, with its summary built from the samples.
fn log(name: &str, tank: bool, n: usize, edit: impl Fn(usize, &mut Sample)) -> VariantLog {
    let mut summary = SummaryBuilder::new(name, name, tank, S_MIN);
    let samples: Vec<Sample> = (0..n)
        .map(|k| {
            let mut s = Sample::zeros(2);
            s.control.t = k as f64 * 1e-3;
            s.control.primary_error = 0.1;
            s.control.tank_energy = 1.0;
            s.control.total_energy = 1.0;
            edit(k, &mut s);
            summary.push(&s);
            s
        })
        .collect();
    VariantLog {
        name: name.into(),
        label: name.into(),
        samples,
        summary: summary.finish(n.saturating_sub(1), 0.0, 0),
    }
}

fn run(scene: &str, logs: Vec<VariantLog>) -> SceneRun {
    SceneRun {
        info: RunInfo {
            scene: scene.into(),
            figure: Default::default(),
            joint_names: vec!["j1".into(), "j2".into()],
            features: RunFeatures::default(),
            samples: 10,
            replay: None,
        },
        logs,
    }
}

/// The two experiments' runs, every variant with `n(name)` quiet samples and its tank on as
/// `tank(name)` says; `edit` changes the samples of every tank-on variant.
fn experiments(n: impl Fn(&str) -> usize, tank: impl Fn(&str) -> bool, edit: impl Fn(usize, &mut Sample) + Copy) -> (SceneRun, SceneRun) {
    let mk = |v: &str| {
        if tank(v) {
            log(v, true, n(v), edit)
        } else {
            log(v, false, n(v), |_, _| {})
        }
    };
    (
        run("paper_experiment_1", vec![mk("1a"), mk("1b"), mk("1c")]),
        run("paper_experiment_2", vec![mk("2a"), mk("2b"), mk("2c")]),
    )
}

fn claim<'a>(claims: &'a [passive_impedance::Claim], id: &str) -> &'a passive_impedance::Claim {
    claims.iter().find(|c| c.id == id).unwrap()
}

/// Contract: a variant whose log has no samples does not panic the claims; every claim about
/// it does not hold, and its text says that nothing was measured and why.
#[test]
fn paper_claims_on_an_empty_log_do_not_panic_and_do_not_hold() {
    let (exp1, exp2) = experiments(|v| if v == "1a" { 0 } else { 10 }, |v| v != "1a", |_, _| {});
    let claims = paper_claims(&exp1, &exp2, S_MIN, S_MAX).expect("every variant is there");
    for id in ["primary", "1a", "1b", "1c"] {
        let c = claim(&claims, id);
        assert!(!c.holds, "{id}: {}", c.measured);
        assert!(
            c.measured.contains("nothing measured") && c.measured.contains("'1a' has no samples"),
            "{id}: {}",
            c.measured
        );
    }
    // The same logs with samples: every claim is measured.
    let (exp1, exp2) = experiments(|_| 10, |v| v != "1a", |_, _| {});
    let claims = paper_claims(&exp1, &exp2, S_MIN, S_MAX).unwrap();
    assert!(claims.iter().all(|c| !c.measured.contains("nothing measured")), "{claims:?}");
}

/// Contract: the "passive" claim with no tank-on variant has nothing to measure, so it does not
/// hold (instead of holding vacuously with "step increase -inf J; tank in [inf, -inf] J").
#[test]
fn passive_claim_without_a_tank_on_variant_does_not_hold() {
    let (exp1, exp2) = experiments(|_| 10, |_| false, |_, _| {});
    let claims = paper_claims(&exp1, &exp2, S_MIN, S_MAX).unwrap();
    let c = claim(&claims, "passive");
    assert!(!c.holds, "{}", c.measured);
    assert!(
        c.measured.contains("nothing measured") && !c.measured.contains("inf"),
        "{}",
        c.measured
    );
}

/// Contract: a NaN in the tank-on logs makes the "passive" claim fail, while the same logs with
/// finite numbers pass it (NaN is not hidden by the maxima).
#[test]
fn passive_claim_fails_on_nan_total_energy() {
    let (exp1, exp2) = experiments(|_| 10, |v| v != "1a", |_, _| {});
    let claims = paper_claims(&exp1, &exp2, S_MIN, S_MAX).unwrap();
    assert!(claim(&claims, "passive").holds, "{}", claim(&claims, "passive").measured);

    let (exp1, exp2) = experiments(
        |_| 10,
        |v| v != "1a",
        |k, s| {
            if k > 0 {
                s.control.total_energy = f64::NAN;
            }
        },
    );
    let claims = paper_claims(&exp1, &exp2, S_MIN, S_MAX).unwrap();
    let c = claim(&claims, "passive");
    assert!(!c.holds, "{}", c.measured);
    assert!(c.measured.contains("NaN") && !c.measured.contains("-inf"), "{}", c.measured);
}

// ------------------------------------------------------------------------------------------
// B: max_rise and the summary
// ------------------------------------------------------------------------------------------

/// Contract: the largest rise of a series with a NaN in it is NaN, not the rise before the NaN;
/// finite series keep their value, an empty one gives 0.
#[test]
fn max_rise_does_not_hide_nan() {
    assert!(max_rise([0.0, f64::NAN]).is_nan());
    assert!(max_rise([0.0, 1.0, f64::NAN, f64::NAN]).is_nan());
    assert!(max_rise([f64::NAN, 0.0, 1.0]).is_nan());
    assert_eq!(max_rise([1.0, 0.0, 2.0, 1.5]), 2.0);
    assert_eq!(max_rise([3.0, 2.0, 1.0]), 0.0);
    assert_eq!(max_rise(std::iter::empty()), 0.0);
}

/// Contract: a summary of samples whose energies and deviation turn NaN reports NaN for their
/// maxima and minima (a diverged run is not "made 0 J", "tank at least 1 J").
#[test]
fn summary_of_nan_samples_is_nan_not_a_finite_figure() {
    let nan_after_first = |k: usize, s: &mut Sample| {
        if k > 0 {
            s.ledger.energy_residual = f64::NAN;
            s.control.total_energy = f64::NAN;
            s.control.tank_energy = f64::NAN;
            s.control.deviation = f64::NAN;
        }
    };
    let s = log("diverged", true, 5, nan_after_first).summary;
    assert!(s.max_residual_window.is_nan(), "{}", s.max_residual_window);
    assert!(s.max_total_energy_step_increase.is_nan(), "{}", s.max_total_energy_step_increase);
    assert!(s.max_total_energy_rise.is_nan(), "{}", s.max_total_energy_rise);
    assert!(s.min_tank_energy.is_nan(), "{}", s.min_tank_energy);
    assert!(s.max_tank_energy.is_nan(), "{}", s.max_tank_energy);
    assert!(s.max_deviation.is_nan(), "{}", s.max_deviation);
    assert!(s.max_energy_residual.is_nan(), "{}", s.max_energy_residual);
    // A tank whose energy is not a number is not known to hold anything: it counts as empty
    // (so the claims that the tank never empties fail), from the first such sample.
    assert_eq!(s.tank_empty_at, Some(1e-3), "{:?}", s.tank_empty_at);
    // The same series, finite: the figures of today.
    let s = log("quiet", true, 5, |k, s| s.control.deviation = k as f64).summary;
    assert_eq!((s.min_tank_energy, s.max_tank_energy, s.max_deviation), (1.0, 1.0, 4.0));
    assert_eq!((s.max_total_energy_step_increase, s.max_residual_window), (0.0, 0.0));
}

// ------------------------------------------------------------------------------------------
// C: names in the robot model
// ------------------------------------------------------------------------------------------

fn model_with(joint_names: &[&str], frame_names: &[&str]) -> Result<RobotModel, ModelError> {
    let joints = joint_names
        .iter()
        .map(|n| Joint::revolute(*n, Isometry3::translation(0.5, 0.0, 0.0), Vector3::z()))
        .collect::<Vec<_>>();
    let bodies = vec![Inertia::point_mass(1.0, Vector3::new(0.25, 0.0, 0.0)); joints.len()];
    let frames = frame_names
        .iter()
        .map(|n| Frame {
            name: n.to_string(),
            body: Some(0),
            placement: Isometry3::identity(),
        })
        .collect();
    RobotModel::new("probe", joints, bodies, frames, "tip", Vector3::zeros())
}

fn refused_name(r: Result<RobotModel, ModelError>, want_element: &str) -> String {
    match r {
        Err(e @ ModelError::Invalid { element, field, .. }) => {
            assert_eq!((element, field), (want_element, "name"), "{e}");
            let text = e.to_string();
            assert_eq!(text.lines().count(), 1, "{text}");
            text
        }
        other => panic!("not refused as a {want_element}'s name: {other:?}"),
    }
}

/// A one-joint URDF whose moving joint is called `name` (XML-escaped).
fn urdf_with_joint(name: &str) -> String {
    let name = name.replace('&', "&amp;").replace('"', "&quot;").replace('<', "&lt;");
    format!(
        r#"<robot name="r"><link name="base"/><link name="tip"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
<joint name="{name}" type="continuous"><parent link="base"/><child link="tip"/><axis xyz="0 0 1"/></joint></robot>"#
    )
}

/// Contract: `RobotModel::new` refuses the joint names the URDF loader refuses (they would
/// break the CSV header and the MJCF), with a `ModelError` naming the joint's `name` field —
/// one rule for both paths.
#[test]
fn robot_model_new_refuses_joint_names_the_urdf_loader_refuses() {
    for bad in ["a,b", "c\nd", "e\u{7}f", "", "with space", "quo\"te", &"x".repeat(129)] {
        refused_name(model_with(&[bad], &["base", "tip"]), "joint");
        // The URDF loader refuses the same names (where XML can carry them).
        if !bad.contains('\n') && !bad.contains('\u{7}') {
            let e = RobotModel::from_urdf_str(&urdf_with_joint(bad), "tip", "probe.urdf").unwrap_err();
            assert!(
                matches!(
                    &e,
                    ModelError::Invalid {
                        element: "joint",
                        field: "name",
                        ..
                    }
                ),
                "{bad:?}: {e}"
            );
        }
    }
    // Plain names are fine on both paths.
    assert!(model_with(&["joint_1.a-b"], &["base", "tip"]).is_ok());
    assert!(RobotModel::from_urdf_str(&urdf_with_joint("joint_1"), "tip", "probe.urdf").is_ok());
}

/// Contract: no two joints and no two frames share a name, and a frame has a name (else the
/// first of two `tip` frames would silently be the tip).
#[test]
fn robot_model_new_refuses_duplicate_and_empty_names() {
    let text = refused_name(model_with(&["same", "same"], &["base", "tip"]), "joint");
    assert!(text.contains("used by another joint"), "{text}");
    let text = refused_name(model_with(&["j1"], &["tip", "base", "tip"]), "frame");
    assert!(text.contains("used by another frame"), "{text}");
    refused_name(model_with(&["j1"], &["", "tip"]), "frame");
    refused_name(model_with(&["j1"], &["ba\nse", "tip"]), "frame");
    // The built-in model and the shipped robots still load.
    let _ = RobotModel::planar_4r();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    for (file, tip) in [
        ("robots/planar_4r.urdf", "ee"),
        ("robots/panda_arm.urdf", "panda_hand_tcp"),
        ("robots/ur5_sized.urdf", "tool0"),
        ("robots/chain_12.urdf", "tip"),
    ] {
        RobotModel::from_urdf_file(root.join(file), tip).unwrap_or_else(|e| panic!("{file}: {e}"));
    }
}

// ------------------------------------------------------------------------------------------
// D: the MJCF
// ------------------------------------------------------------------------------------------

/// Contract: `arm_mjcf` refuses a world whose numbers are not a world, naming the field, before
/// writing any text (no `timestep="NaN"`, `iterations="0"`, `armature="inf"`).
#[test]
fn arm_mjcf_refuses_nonsense_worlds_naming_the_field() {
    let model = RobotModel::planar_4r();
    let arm = ArmParams::default();
    let ok = MjcfWorld {
        arm: &arm,
        obstacles: &[],
        timestep: 1e-3,
        integrator: MujocoIntegrator::Euler,
        iterations: 100,
    };
    let xml = arm_mjcf(&model, &ok).expect("a valid world");
    assert!(xml.contains(r#"timestep="1e-3""#), "{xml}");

    let field = |world: &MjcfWorld| arm_mjcf(&model, world).expect_err("refused").field;
    assert_eq!(
        field(&MjcfWorld {
            timestep: f64::NAN,
            ..ok.clone()
        }),
        "timestep"
    );
    assert_eq!(
        field(&MjcfWorld {
            timestep: 0.0,
            ..ok.clone()
        }),
        "timestep"
    );
    assert_eq!(
        field(&MjcfWorld {
            iterations: 0,
            ..ok.clone()
        }),
        "iterations"
    );
    for (bad, want) in [
        (
            ArmParams {
                base: [f64::NAN, 0.0, 0.0],
                ..ArmParams::default()
            },
            "arm.base",
        ),
        (
            ArmParams {
                link_radius: -1.0,
                ..ArmParams::default()
            },
            "arm.link_radius",
        ),
        (
            ArmParams {
                armature: f64::INFINITY,
                ..ArmParams::default()
            },
            "arm.armature",
        ),
    ] {
        assert_eq!(field(&MjcfWorld { arm: &bad, ..ok.clone() }), want);
    }
    let nan_ball = [Obstacle::fixed(ObstacleShape::Ball { radius: f64::NAN }, [0.5, 0.0, 0.0])];
    assert!(
        field(&MjcfWorld {
            obstacles: &nan_ball,
            ..ok.clone()
        })
        .starts_with("obstacles[0].shape")
    );
    let far_ball = [
        Obstacle::fixed(ObstacleShape::Ball { radius: 0.1 }, [0.5, 0.0, 0.0]),
        Obstacle::fixed(ObstacleShape::Ball { radius: 0.1 }, [f64::INFINITY, 0.0, 0.0]),
    ];
    assert_eq!(
        field(&MjcfWorld {
            obstacles: &far_ball,
            ..ok.clone()
        }),
        "obstacles[1].position"
    );
}
