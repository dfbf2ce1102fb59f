//! Hostile values through the r-level API (issue 17): every malformed level, state, command and
//! scene schedule is refused with a located error; nothing panics, nothing turns NaN, and a
//! refused call leaves the controller as it was.

mod common;
use Coordinate::*;
use passive_impedance::prelude::*;
use std::path::Path;

fn base() -> (Arc<RobotModel>, ControllerParams, Vec<f64>) {
    let s = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/panda_three_levels.ron")).unwrap();
    (s.model.clone(), s.variants[0].params.clone(), s.q0.clone())
}

fn refused(what: &str, edit: impl FnOnce(&mut ControllerParams), field: &str) {
    let (model, mut p, q0) = base();
    edit(&mut p);
    match Controller::new(model, p, &q0) {
        Ok(_) => panic!("{what}: accepted"),
        Err(e) => assert!(e.to_string().contains(field), "{what}: {e} does not name {field}"),
    }
}

#[test]
fn malformed_levels_are_refused_with_their_field() {
    let translation = |p: &mut ControllerParams| {
        p.levels[0].coordinates = vec![Z];
        p.levels[0].target = vec![0.4];
        p.levels[0].orientation = None;
        p.levels[0].rotational_stiffness = None;
        p.levels[0].rotational_damping = None;
        p.levels[0].stiffness = Some(Stiffness::constant(100.0));
        p.levels[0].damping = Some(Gain::Isotropic(10.0));
    };
    refused("no coordinates", |p| p.levels[0].coordinates.clear(), "levels[0].coordinates");
    refused(
        "a rotation subset",
        |p| p.levels[0].coordinates = vec![RX, RY],
        "levels[0].coordinates",
    );
    refused("twice", |p| p.levels[0].coordinates = vec![RX, RX, RY, RZ], "levels[0].coordinates");
    refused(
        "rotation before translation",
        |p| p.levels[0].coordinates = vec![RX, RY, RZ, X],
        "levels[0].coordinates",
    );
    refused("unknown frame", |p| p.levels[0].frame = Some("nowhere".into()), "levels[0].frame");
    refused(
        "a NaN orientation",
        |p| p.levels[0].orientation = Some([f64::NAN, 0.0, 0.0]),
        "levels[0].orientation",
    );
    refused(
        "a huge orientation",
        |p| p.levels[0].orientation = Some([1e300, 0.0, 0.0]),
        "levels[0].orientation",
    );
    refused(
        "no rotational stiffness",
        |p| p.levels[0].rotational_stiffness = None,
        "levels[0].rotational_stiffness",
    );
    refused(
        "a negative rotational stiffness",
        |p| p.levels[0].rotational_stiffness = Some(Stiffness::constant(-1.0)),
        "levels[0].rotational_stiffness",
    );
    refused(
        "a NaN rotational damping",
        |p| p.levels[0].rotational_damping = Some(Gain::Isotropic(f64::NAN)),
        "levels[0].rotational_damping",
    );
    refused(
        "a stiffness with no translation",
        |p| p.levels[0].stiffness = Some(Stiffness::constant(1.0)),
        "levels[0].stiffness",
    );
    refused("a NaN drift gain", |p| p.levels[0].drift_gain = f64::NAN, "levels[0].drift_gain");
    refused("a negative drift gain", |p| p.levels[0].drift_gain = -1.0, "levels[0].drift_gain");
    refused(
        "a NaN target",
        |p| {
            translation(p);
            p.levels[0].target = vec![f64::NAN];
        },
        "levels[0].target",
    );
    refused(
        "a target of the wrong length",
        |p| {
            translation(p);
            p.levels[0].target = vec![0.1, 0.2];
        },
        "levels[0].target",
    );
    refused(
        "a far target",
        |p| {
            translation(p);
            p.levels[0].target = vec![1e9];
        },
        "levels[0].target",
    );
    refused(
        "infinite damping",
        |p| {
            translation(p);
            p.levels[0].damping = Some(Gain::Isotropic(f64::INFINITY));
        },
        "levels[0].damping",
    );
    refused(
        "a non-symmetric damping",
        |p| {
            translation(p);
            p.levels[0].damping = Some(Gain::Matrix(vec![vec![1.0]]));
            p.levels[0].damping = Some(Gain::Diagonal(vec![1.0, 2.0]));
        },
        "levels[0].damping",
    );
    refused(
        "no null space left",
        |p| p.levels.push(p.levels[0].clone()),
        "levels[1].coordinates",
    );
    refused(
        "too many levels",
        |p| {
            let mut l = p.levels[0].clone();
            l.coordinates = vec![X];
            l.target = vec![0.1];
            l.orientation = None;
            l.rotational_stiffness = None;
            l.rotational_damping = None;
            l.stiffness = Some(Stiffness::constant(1.0));
            l.damping = Some(Gain::Isotropic(1.0));
            p.levels = vec![l; 7];
        },
        "levels",
    );
    // The same level twice: the stacked Jacobian has rank loss everywhere.
    refused(
        "a level repeating the primary task",
        |p| {
            translation(p);
            p.levels[0].coordinates = vec![X];
            p.levels[0].target = vec![0.4];
            p.levels[0].frame = Some("panda_hand_tcp".into());
        },
        "levels[0].coordinates",
    );
}

#[test]
fn hostile_states_and_commands_change_nothing() {
    let (model, p, q0) = base();
    let n = q0.len();
    let mut c = Controller::new(model, p, &q0).unwrap();
    let qd = vec![0.1; n];
    c.step(0.0, &q0, &qd, 1e-3).unwrap();
    let before = format!("{:?}", c.state());
    let good = c.state().clone();
    let mut bad_states = Vec::new();
    for edit in 0..6 {
        let mut s = good.clone();
        match edit {
            0 => s.level_state = DVector::zeros(0),
            1 => s.level_state = DVector::zeros(9),
            2 => s.level_state[0] = f64::NAN,
            3 => s.level_state.fill(0.0),
            4 => s.level_state[1] = 5.0,
            _ => s.level_state[0] = f64::INFINITY,
        }
        bad_states.push(s);
    }
    for (i, s) in bad_states.iter().enumerate() {
        assert!(c.set_state(s).is_err(), "state edit {i} accepted");
        // A trial state of an evaluation (a stage of the reference engine) may hold an
        // orientation that is not quite unit; anything else is refused there too.
        if i != 4 {
            assert!(c.evaluate(0.0, &q0, &qd, s, FlowScales::ONE).is_err(), "state edit {i} evaluated");
        }
        assert_eq!(before, format!("{:?}", c.state()), "state edit {i} changed the controller");
    }
    let r = c.level_count();
    for (level, cmd) in [
        (0, StiffnessCommand::Translational(vec![1.0; 3])),
        (r + 1, StiffnessCommand::Joint(vec![1.0; n])),
        (usize::MAX, StiffnessCommand::Joint(vec![1.0; n])),
        (2, StiffnessCommand::Rotational(Matrix3::from_element(f64::NAN))),
        (2, StiffnessCommand::Rotational(Matrix3::identity() * -1.0)),
        (
            2,
            StiffnessCommand::Rotational(Matrix3::new(1.0, 2.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)),
        ),
        (2, StiffnessCommand::Translational(vec![1.0; 3])),
        (2, StiffnessCommand::Joint(vec![1.0; n])),
        (1, StiffnessCommand::Translational(vec![1e300; 3])),
        (r, StiffnessCommand::Joint(vec![1.0; n + 1])),
        (r, StiffnessCommand::Rotational(Matrix3::identity())),
    ] {
        let params = format!("{:?}", c.params());
        assert!(c.set_stiffness(level, cmd.clone()).is_err(), "level {level} {cmd:?} accepted");
        assert_eq!(params, format!("{:?}", c.params()));
    }
    // A change of the levels' layout while running is refused; the same layout is accepted.
    let mut p = c.params().clone();
    p.levels.clear();
    assert!(c.set_params(p).is_err());
    let mut p = c.params().clone();
    p.levels[0].orientation = Some([3.0, 0.1, 0.0]);
    assert!(c.set_params(p).is_err(), "a middle level's target cannot jump unpaid");
    let mut p = c.params().clone();
    p.levels[0].drift_gain = 2.0;
    c.set_params(p).unwrap();
    let d = c.step(1e-3, &q0, &qd, 1e-3).unwrap();
    assert!(d.all_finite());
    // A drift gain the control period cannot resolve is refused by the step, naming it.
    let mut p = c.params().clone();
    p.levels[0].drift_gain = 1e5;
    c.set_params(p).unwrap();
    let e = c.step(2e-3, &q0, &qd, 1e-3).unwrap_err();
    assert!(e.to_string().contains("levels.drift_gain"), "{e}");
}

#[test]
fn hostile_stiffness_schedules_are_refused_at_load() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let src = std::fs::read_to_string(root.join("scenes/panda_three_levels_push.ron")).unwrap();
    let first = "(t: 1.0, level: 2, rotational: true, stiffness: Isotropic(60.0)),";
    assert!(src.contains(first));
    for (bad, field) in [
        (
            "(t: -1.0, level: 2, rotational: true, stiffness: Isotropic(60.0)),",
            "stiffness_commands[0].t",
        ),
        (
            "(t: 9.0, level: 2, rotational: true, stiffness: Isotropic(60.0)),",
            "stiffness_commands[1].t",
        ),
        ("(t: 1.0, level: 0, stiffness: Isotropic(60.0)),", "stiffness_commands[0]"),
        ("(t: 1.0, level: 9, stiffness: Isotropic(60.0)),", "stiffness_commands[0]"),
        ("(t: 1.0, level: 2, stiffness: Isotropic(60.0)),", "stiffness_commands[0]"),
        (
            "(t: 1.0, level: 3, rotational: true, stiffness: Isotropic(60.0)),",
            "stiffness_commands[0]",
        ),
        (
            "(t: 1.0, level: 2, rotational: true, stiffness: Isotropic(-60.0)),",
            "stiffness_commands[0]",
        ),
        ("(t: 1.0, level: 1, stiffness: Diagonal([1.0])),", "stiffness_commands[0].stiffness"),
        (
            "(t: 1.0, level: 3, stiffness: Diagonal([1.0, 2.0])),",
            "stiffness_commands[0].stiffness",
        ),
        (
            "(t: 1.0, level: 2, rotational: true, stiffness: Matrix([[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])),",
            "stiffness_commands[0]",
        ),
    ] {
        let text = src.replace(first, bad);
        let e = Scene::load_str(&text, &root.join("scenes/x.ron"))
            .err()
            .unwrap_or_else(|| panic!("{bad} was accepted"));
        assert!(e.to_string().contains(field), "{bad}: {e}");
        assert!(!e.to_string().contains('\n'), "one line: {e}");
    }
}
