//! An independent adversarial probe of the public API (the controller and its parameter types,
//! the robot model and the dynamics functions, the reference and rapier engines, the bevy
//! plugin), looking for what `tests/hostile_api.rs` does not cover. Same pattern: every case in
//! its own process (`--exact probe_adversarial_child` with `PROBE_CASE=<name>`), killed after
//! 20 s, so a panic, an abort, an out-of-memory or a hang is the case's failure and not the
//! suite's. `PROBE_ONLY=<substring>` runs a subset.
//!
//! The contract checked: no panic from the public API with any value of its types; invalid
//! values refused with an error (or, in the plugin, never applied and reported); a refused call
//! leaves the object bit-identical; every `Ok` result is finite; nothing invalid is accepted
//! silently. A failing case documents a bug: its assertion is kept as it is.
#![cfg(feature = "bevy")]

use bevy_app::{App, Update};
use bevy_ecs::message::Messages;
use bevy_ecs::prelude::*;
use nalgebra::{DVector, Isometry3, Matrix3, UnitQuaternion, Vector3};
use passive_impedance::prelude::*;
use passive_impedance::{AcceptedParams, ArmFault, Frame, Inertia, Obstacle, ObstacleShape};
use std::io::Read;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[path = "common/api_fixtures.rs"]
mod api_fixtures;
use api_fixtures::*;

// ------------------------------------------------------------------------------------------
// The runner (the skeleton of tests/hostile_api.rs)
// ------------------------------------------------------------------------------------------

const CHILD_TIMEOUT: Duration = Duration::from_secs(20);
const WORKERS: usize = 3;

struct Outcome {
    name: &'static str,
    passed: bool,
    status: String,
    stderr: String,
    seconds: f64,
}

fn run_child(name: &'static str, dir: &std::path::Path) -> Outcome {
    let start = Instant::now();
    let out_path = dir.join(format!("{name}.out"));
    let err_path = dir.join(format!("{name}.err"));
    let stdout = std::fs::File::create(&out_path).unwrap();
    let stderr = std::fs::File::create(&err_path).unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "probe_adversarial_child", "--nocapture", "--test-threads", "1"])
        .env("PROBE_CASE", name)
        .env("RUST_BACKTRACE", "0")
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(stderr)
        .spawn()
        .expect("spawn the test binary");
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if start.elapsed() > CHILD_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let mut err = String::new();
    let _ = std::fs::File::open(&err_path).and_then(|mut f| f.read_to_string(&mut err));
    let (passed, status) = match status {
        Some(s) if s.success() => (true, "exit 0".to_string()),
        Some(s) => (false, format!("{s}")),
        None => (false, format!("hung: killed after {} s", CHILD_TIMEOUT.as_secs())),
    };
    Outcome {
        name,
        passed,
        status,
        stderr: err,
        seconds: start.elapsed().as_secs_f64(),
    }
}

#[test]
fn probe_adversarial() {
    if std::env::var_os("PROBE_CASE").is_some() {
        return;
    }
    let all = cases();
    let mut names: Vec<&str> = all.iter().map(|c| c.0).collect();
    names.sort();
    for w in names.windows(2) {
        assert_ne!(w[0], w[1], "duplicate case name");
    }
    let only = std::env::var("PROBE_ONLY").ok();
    let selected: Vec<&'static str> = all
        .iter()
        .map(|c| c.0)
        .filter(|n| only.as_deref().is_none_or(|o| n.contains(o)))
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::new());
    let started = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..WORKERS {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&name) = selected.get(i) else { break };
                    let o = run_child(name, dir.path());
                    results.lock().unwrap().push((i, o));
                }
            });
        }
    });
    let mut results = results.into_inner().unwrap();
    results.sort_by_key(|r| r.0);
    let failed: Vec<&Outcome> = results.iter().map(|r| &r.1).filter(|o| !o.passed).collect();
    let n = results.len();
    println!(
        "adversarial probe: {n} cases, {} passed, {} failed ({:.1} s)",
        n - failed.len(),
        failed.len(),
        started.elapsed().as_secs_f64()
    );
    for o in &failed {
        println!("FAILED {} ({}, {:.1} s)\n{}", o.name, o.status, o.seconds, tail(&o.stderr));
    }
    assert_eq!(failed.len(), 0, "{} of {n} adversarial cases failed (listed above)", failed.len());
}

#[test]
fn probe_adversarial_child() {
    let Ok(name) = std::env::var("PROBE_CASE") else { return };
    let all = cases();
    let case = all
        .iter()
        .find(|c| c.0 == name)
        .unwrap_or_else(|| panic!("unknown probe case {name}"));
    (case.1)();
}

// ------------------------------------------------------------------------------------------
// Fixtures (the benign controller and its history, as in tests/hostile_api.rs)
// ------------------------------------------------------------------------------------------

const DT: f64 = 1e-3;

fn panda() -> Arc<RobotModel> {
    Arc::new(
        RobotModel::from_urdf_file(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/panda_arm.urdf"),
            "panda_hand_tcp",
        )
        .unwrap(),
    )
}

fn mid() -> (f64, Vec<f64>, Vec<f64>) {
    let t = 10.0 * DT;
    let (q, qd) = benign(t);
    (t, q, qd)
}

fn snapshot(c: &Controller) -> Vec<f64> {
    let mut v = Vec::new();
    push_diag(c.diagnostics(), &mut v);
    push_state(c.state(), &mut v);
    push_v(&mut v, c.torque());
    v
}

fn r<T, E: std::fmt::Display>(x: Result<T, E>) -> Result<(), String> {
    x.map(|_| ()).map_err(|e| e.to_string())
}

/// A refused call: `Err`, the controller unchanged, the history with the call equal to the
/// history alone.
fn refused_unchanged(what: &str, build: impl Fn() -> Controller, call: impl FnOnce(&mut Controller) -> Result<(), String>) {
    let mut a = build();
    let mut ha = Vec::new();
    history(&mut a, 0..10, &mut ha);
    let before = snapshot(&a);
    match call(&mut a) {
        Ok(()) => panic!("{what}: accepted (it must be refused with an Err)"),
        Err(e) => eprintln!("{what}: refused: {e}"),
    }
    assert_same_bits(
        &format!("{what}: the controller right after the refused call"),
        &snapshot(&a),
        &before,
    );
    history(&mut a, 10..20, &mut ha);
    let mut b = build();
    let mut hb = Vec::new();
    history(&mut b, 0..20, &mut hb);
    assert_same_bits(
        &format!("{what}: the history with the refused call against the history alone"),
        &ha,
        &hb,
    );
}

fn new_refused(what: &str, f: impl FnOnce(&mut ControllerParams)) {
    let mut p = params4();
    f(&mut p);
    match Controller::new(model4(), p, &q0()) {
        Ok(_) => panic!("{what}: Controller::new accepted the parameters"),
        Err(e) => eprintln!("{what}: refused: {e}"),
    }
}

/// A controller's own state is one its own `set_state` (and `evaluate`) accept: a state the
/// controller reached through `Ok` calls only is not invalid.
fn own_state_accepted(what: &str, c: &mut Controller) {
    let s = c.state().clone();
    let mut v = Vec::new();
    push_state(&s, &mut v);
    assert_finite(&format!("{what}: the state"), &v);
    if let Err(e) = c.set_state(&s) {
        panic!(
            "{what}: the controller reached, through Ok calls only, a state its own set_state refuses: {e} (internal primary target {:?}, null target {:?}, applied torque {:?})",
            s.primary_target.as_slice(),
            s.null_target.as_slice(),
            s.applied_torque.as_slice()
        );
    }
}

/// Runs `steps` samples at rest at q0 (the arm held by the test); every Ok finite.
fn run_at_rest(c: &mut Controller, from: usize, steps: usize) {
    let q = q0();
    for k in from..from + steps {
        let t = k as f64 * DT;
        match c.step(t, &q, &[0.0; 4], DT) {
            Ok(d) => {
                let mut v = Vec::new();
                push_diag(d, &mut v);
                assert_finite(&format!("step {k}"), &v);
            }
            Err(e) => panic!("step {k} at rest was refused: {e}"),
        }
    }
}

/// Within `limit` seconds.
fn quickly<T>(what: &str, limit: f64, f: impl FnOnce() -> T) -> T {
    let start = Instant::now();
    let out = f();
    let s = start.elapsed().as_secs_f64();
    assert!(s < limit, "{what}: took {s:.2} s (more than {limit} s)");
    out
}

/// The parts of a planar nR arm about z (point masses `mass` at each link's centre).
#[allow(clippy::approx_constant)]
fn planar_parts(n: usize, link: f64, mass: f64) -> (Vec<Joint>, Vec<Inertia>, Vec<Frame>) {
    let mut joints = Vec::new();
    let mut bodies = Vec::new();
    let mut frames = vec![Frame {
        name: "base".into(),
        body: None,
        placement: Isometry3::identity(),
    }];
    for i in 0..n {
        let x = if i == 0 { 0.0 } else { link };
        joints.push(
            Joint::revolute(format!("joint{}", i + 1), Isometry3::translation(x, 0.0, 0.0), Vector3::z()).with_limits(JointLimits {
                lower: -6.2832,
                upper: 6.2832,
                velocity: 20.0,
                effort: 200.0,
            }),
        );
        bodies.push(Inertia::point_mass(mass, Vector3::new(link / 2.0, 0.0, 0.0)));
        frames.push(Frame {
            name: format!("link{}", i + 1),
            body: Some(i),
            placement: Isometry3::identity(),
        });
    }
    frames.push(Frame {
        name: "ee".into(),
        body: Some(n - 1),
        placement: Isometry3::translation(link, 0.0, 0.0),
    });
    (joints, bodies, frames)
}

fn planar_model(n: usize, link: f64, mass: f64) -> RobotModel {
    let (j, b, f) = planar_parts(n, link, mass);
    RobotModel::new("planar", j, b, f, "ee", Vector3::new(0.0, -9.81, 0.0)).expect("the planar arm is valid")
}

/// Every Ok result of the dynamics functions at (q, q̇, q̈, τ) is finite.
fn dynamics_ok_finite(what: &str, model: &RobotModel, q: &[f64], qd: &[f64], qdd: &[f64], tau: &[f64]) {
    use passive_impedance::dynamics as dy;
    let mut data = Data::new(model);
    let check = |name: &str, v: Option<Vec<f64>>| {
        if let Some(v) = v {
            assert_finite(&format!("{what}: dynamics::{name} returned Ok"), &v);
        }
    };
    check(
        "mass_matrix",
        dy::mass_matrix(model, &mut data, q).ok().map(|m| m.as_slice().to_vec()),
    );
    check(
        "coriolis_matrix",
        dy::coriolis_matrix(model, &mut data, q, qd).ok().map(|m| m.as_slice().to_vec()),
    );
    check(
        "gravity_torque",
        dy::gravity_torque(model, &mut data, q).ok().map(|m| m.as_slice().to_vec()),
    );
    check(
        "nonlinear_effects",
        dy::nonlinear_effects(model, &mut data, q, qd).ok().map(|m| m.as_slice().to_vec()),
    );
    check(
        "inverse_dynamics",
        dy::inverse_dynamics(model, &mut data, q, qd, qdd)
            .ok()
            .map(|m| m.as_slice().to_vec()),
    );
    check(
        "forward_dynamics",
        dy::forward_dynamics(model, &mut data, q, qd, tau)
            .ok()
            .map(|m| m.as_slice().to_vec()),
    );
    check("kinetic_energy", dy::kinetic_energy(model, &mut data, q, qd).ok().map(|e| vec![e]));
    check("jacobian", dy::jacobian(model, &mut data, q).ok().map(|m| m.as_slice().to_vec()));
    check(
        "jacobian_time_derivative",
        dy::jacobian_time_derivative(model, &mut data, q, qd)
            .ok()
            .map(|m| m.as_slice().to_vec()),
    );
}

// ------------------------------------------------------------------------------------------
// The rapier plant
// ------------------------------------------------------------------------------------------

/// A sim built with hostile construction arguments: `add_arm` refuses the arm, or the stepped
/// arm stays finite.
fn sim_refused_or_finite(what: &str, gravity: Vector3<f64>, timing: Timing) {
    let mut s = match RapierSim::new(gravity, timing, 4) {
        Ok(s) => s,
        Err(e) => return eprintln!("{what}: RapierSim::new refused: {e}"),
    };
    let mut spec = arm_spec([0.0; 3]);
    if gravity.iter().all(|g| g.is_finite()) {
        spec.model = Arc::new(RobotModel::planar_4r().with_gravity(gravity).unwrap());
    }
    match s.add_arm(spec) {
        Err(e) => {
            eprintln!("{what}: add_arm refused: {e}");
            return;
        }
        Ok(_) => eprintln!("{what}: add_arm accepted the arm"),
    }
    for k in 0..20 {
        s.step();
        let a = &s.arms()[0];
        if let Some(bad) = a.sample().first_non_finite() {
            panic!(
                "{what}: accepted, and at period {k} the arm's sample is not finite: {bad} (fault: {:?})",
                a.fault()
            );
        }
    }
}

// ------------------------------------------------------------------------------------------
// The plugin
// ------------------------------------------------------------------------------------------

/// An app with the plugin (one control period per `update`) and every message it sent.
struct Harness {
    app: App,
    msgs: Vec<PassiveImpedanceError>,
}

impl Harness {
    fn new(config: PassiveImpedanceParams) -> Self {
        let mut app = App::new();
        app.insert_resource(config);
        app.add_plugins(PassiveImpedancePlugin::default().in_schedule(Update));
        app.add_message::<PassiveImpedanceError>();
        app.finish();
        app.cleanup();
        Self { app, msgs: Vec::new() }
    }

    fn run(&mut self, n: usize) {
        for _ in 0..n {
            self.app.update();
            self.drain();
        }
    }

    fn drain(&mut self) {
        if let Some(mut m) = self.app.world_mut().get_resource_mut::<Messages<PassiveImpedanceError>>() {
            self.msgs.extend(m.drain());
        }
    }

    fn world(&self) -> &World {
        self.app.world()
    }

    fn world_mut(&mut self) -> &mut World {
        self.app.world_mut()
    }

    fn spawn_arm(&mut self, base: [f64; 3]) -> Entity {
        self.world_mut().spawn(arm_bundle(base)).id()
    }

    fn counts(&self) -> (usize, usize) {
        let w = &self.world().resource::<RapierWorld>().0;
        (w.bodies.len(), w.colliders.len())
    }

    fn messages_for(&self, e: Option<Entity>) -> Vec<&PassiveImpedanceError> {
        self.msgs.iter().filter(|m| m.entity == e).collect()
    }

    fn assert_message(&self, e: Option<Entity>, what: &str) {
        assert!(
            !self.messages_for(e).is_empty(),
            "{what}: no PassiveImpedanceError {{ entity: {e:?}, .. }} was sent (messages: {:?})",
            self.msgs
        );
        eprintln!("{what}: reported: {:?}", self.messages_for(e)[0].error);
    }
}

const BASES: [[f64; 3]; 2] = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]];

fn arm_bits(w: &World, e: Entity) -> Vec<f64> {
    let mut v = Vec::new();
    let s = w.get::<JointState>(e).expect("the arm has a JointState");
    push_v(&mut v, &s.q);
    push_v(&mut v, &s.qd);
    push_v(&mut v, &w.get::<JointTorques>(e).expect("the arm has JointTorques").0);
    let sample = &w.get::<ArmSample>(e).expect("the arm has an ArmSample").0;
    push_v(&mut v, &sample.q);
    push_v(&mut v, &sample.qd);
    push_diag(&sample.control, &mut v);
    v
}

/// The arm is built, finite, its record too; returns its kinetic energy.
fn arm_finite(w: &World, e: Entity, what: &str) -> f64 {
    let Some(s) = w.get::<JointState>(e) else {
        match w.get::<ArmSpawnFailed>(e) {
            Some(f) => panic!("{what}: the arm was not built: ArmSpawnFailed({})", f.0),
            None => panic!("{what}: the arm has no JointState (and no ArmSpawnFailed)"),
        }
    };
    let mut v = Vec::new();
    push_v(&mut v, &s.q);
    push_v(&mut v, &s.qd);
    assert_finite(&format!("{what}: the arm's joint state"), &v);
    if let Some(bad) = w.get::<ArmSample>(e).and_then(|s| s.0.first_non_finite()) {
        panic!("{what}: the arm's sample: {bad}");
    }
    let model = w.get::<Arm>(e).unwrap().model.clone();
    let mut data = Data::new(&model);
    passive_impedance::dynamics::kinetic_energy(&model, &mut data, s.q.as_slice(), s.qd.as_slice()).unwrap_or(f64::NAN)
}

fn assert_arm_sane(w: &World, e: Entity, what: &str) {
    let ke = arm_finite(w, e, what);
    assert!(ke < 50.0, "{what}: the arm's kinetic energy is {ke} J");
}

/// An arm run alongside a reference run of the same arm: `edit` is applied to the first
/// harness after `at` periods (and `each` before every later period); returns both harnesses.
fn edited_run(
    total: usize,
    at: usize,
    edit: impl Fn(&mut World, Entity),
    each: impl Fn(&mut World, Entity, usize),
) -> (Harness, Harness, Entity) {
    let mut a = Harness::new(plugin_config());
    let mut b = Harness::new(plugin_config());
    let e = a.spawn_arm(BASES[0]);
    let eb = b.spawn_arm(BASES[0]);
    assert_eq!(e, eb);
    for k in 0..total {
        if k == at {
            edit(a.world_mut(), e);
        }
        if k >= at {
            each(a.world_mut(), e, k);
        }
        a.run(1);
        b.run(1);
    }
    (a, b, e)
}

fn pose_command(position: Vector3<f64>) -> PoseCommand {
    PoseCommand::at_rest(position, UnitQuaternion::identity())
}

fn scripted_ball(points: &[(f64, [f64; 3])]) -> Obstacle {
    let mut o = ball(0.05, points[0].1);
    o.script = points
        .iter()
        .map(|&(t, position)| PoseWaypoint {
            t,
            position,
            rpy: [0.0; 3],
        })
        .collect();
    o
}

// ------------------------------------------------------------------------------------------
// The cases
// ------------------------------------------------------------------------------------------

fn cases() -> Vec<(&'static str, fn())> {
    let mut v: Vec<(&'static str, fn())> = Vec::new();
    let mut c = |name: &'static str, f: fn()| v.push((name, f));

    // --- Controller: bounds just inside / just outside -------------------------------------
    c("ctl_measurement_bounds_exact", || {
        let (t, q, qd) = mid();
        // Just inside: accepted and finite.
        for (what, t_, qd_) in [
            ("qd = +1e3", t, {
                let mut v = qd.clone();
                v[0] = 1e3;
                v
            }),
            ("t = -1e9", -1e9, qd.clone()),
            ("t = 1e9", 1e9, qd.clone()),
        ] {
            let mut ctl = controller();
            let mut h = Vec::new();
            history(&mut ctl, 0..10, &mut h);
            let mut out = Vec::new();
            push_diag(
                ctl.step(t_, &q, &qd_, DT).unwrap_or_else(|e| panic!("{what}: refused: {e}")),
                &mut out,
            );
            assert_finite(what, &out);
        }
        // Just outside: refused, nothing changed.
        let mut fast = qd.clone();
        fast[2] = -1e3 * (1.0 + f64::EPSILON);
        refused_unchanged("qd = −1e3(1+ε)", controller, |c| r(c.step(t, &q, &fast, DT)));
        refused_unchanged("t = 1e9(1+ε)", controller, |c| r(c.step(1e9 * (1.0 + f64::EPSILON), &q, &qd, DT)));
        let mut far = q.clone();
        far[1] = passive_impedance::RobotModel::planar_4r().joints()[1].limits.upper + 1.0 + 1e-9;
        refused_unchanged("q 1e-9 beyond the limit margin", controller, |c| r(c.step(t, &far, &qd, DT)));
    });
    c("ctl_subnormal_dt_and_negative_zero", || {
        // dt = 5e-324 is in (0, 1]: either refused (nothing changed) or accepted and finite,
        // and the next benign step is finite too.
        let mut a = controller();
        let mut h = Vec::new();
        history(&mut a, 0..10, &mut h);
        let (t, q, qd) = mid();
        let before = snapshot(&a);
        match a.step(t, &q, &qd, 5e-324) {
            Ok(d) => {
                let mut out = Vec::new();
                push_diag(d, &mut out);
                assert_finite("dt = 5e-324", &out);
            }
            Err(e) => {
                eprintln!("dt 5e-324 refused: {e}");
                assert_same_bits("after the refused subnormal step", &snapshot(&a), &before);
            }
        }
        let mut out = Vec::new();
        push_diag(a.step(t + DT, &q, &qd, DT).expect("the next benign step"), &mut out);
        assert_finite("the step after dt = 5e-324", &out);
        // −0.0 everywhere a 0 is allowed.
        let mut b = controller_with(|p| {
            p.null_space.target[1] = -0.0;
            p.primary.stiffness = Stiffness::constant(-0.0);
            p.null_space.drift_gain = -0.0;
            p.tank.kappa = [-0.0, -0.0];
        });
        let mut h = Vec::new();
        history(&mut b, 0..5, &mut h);
        let mut out = Vec::new();
        push_diag(b.step(-0.0, &q, &[-0.0; 4], DT).expect("t = −0, q̇ = −0"), &mut out);
        assert_finite("−0.0", &out);
        own_state_accepted("−0.0", &mut b);
    });
    c("ctl_gains_at_max_gain_finite", || {
        // K = D = 1e9 (the bound itself) on both levels, q̇ at its bound: every Ok finite.
        let mut ctl = controller_with(|p| {
            p.primary.stiffness = Stiffness::constant(1e9);
            p.primary.damping = Gain::Isotropic(1e9);
            p.null_space.stiffness = Stiffness::constant(1e9);
            p.null_space.damping = Gain::Isotropic(1e9);
            p.tank.s_max = 1e9;
            p.tank.initial = 1e9;
        });
        let (t, q, _) = mid();
        for k in 0..5 {
            if let Ok(d) = ctl.step(t + k as f64 * DT, &q, &[1e3, -1e3, 1e3, -1e3], DT) {
                let mut out = Vec::new();
                push_diag(d, &mut out);
                assert_finite("gains 1e9, q̇ 1e3", &out);
            }
        }
        // Just above: refused.
        new_refused("K1 1e9(1+ε)", |p| {
            p.primary.stiffness = Stiffness::constant(1e9 * (1.0 + f64::EPSILON))
        });
        new_refused("D2 1e9(1+ε)", |p| {
            p.null_space.damping = Gain::Isotropic(1e9 * (1.0 + f64::EPSILON))
        });
    });
    c("ctl_profiles_extreme_rates_and_times", || {
        // ω = 1e6 at t = 1e9, a ramp over 1 ulp, a piecewise profile at ±1e7 s: finite.
        let tiny = 1.0f64;
        let ramp_end = f64::from_bits(tiny.to_bits() + 1);
        for (what, prof) in [
            (
                "sinusoid ω 1e6",
                Profile::Sinusoid {
                    amplitude: 10.0,
                    omega: 1e6,
                    phase: 1e3,
                },
            ),
            (
                "ramp over one ulp",
                Profile::RaisedCosineRamp {
                    final_value: 10.0,
                    t_min: tiny,
                    t_max: ramp_end,
                },
            ),
            (
                "piecewise at ±1e7 s",
                Profile::PiecewiseLinear {
                    samples: vec![(-1e7, 0.0), (1e7, 20.0)],
                },
            ),
        ] {
            let mut ctl = controller_with(|p| p.null_space.stiffness.variable = prof.clone());
            let q = q0();
            for t in [0.0, 1.0, ramp_end, 1e9, -1e9] {
                if let Ok(d) = ctl.step(t, &q, &[0.1; 4], DT) {
                    let mut out = Vec::new();
                    push_diag(d, &mut out);
                    assert_finite(&format!("{what} at t = {t}"), &out);
                }
            }
        }
    });

    // --- Huge inputs: refused quickly, no OOM --------------------------------------------
    c("huge_vectors_refused_fast", || {
        const BIG: usize = 1_000_000;
        quickly("1e6-entry inputs", 5.0, || {
            new_refused("K2 Diagonal of 1e6", |p| {
                p.null_space.stiffness.constant = Gain::Diagonal(vec![1.0; BIG])
            });
            new_refused("D1 Matrix of 1e6 rows", |p| {
                p.primary.damping = Gain::Matrix(vec![vec![1.0; 2]; BIG])
            });
            new_refused("D2 Matrix 4 rows of 1e6", |p| {
                p.null_space.damping = Gain::Matrix(vec![vec![1.0; BIG]; 4])
            });
            new_refused("weights of 1e6", |p| p.primary.stiffness.weights = Some(vec![1.0; BIG]));
            new_refused("piecewise profile of 1e6 samples", |p| {
                p.null_space.stiffness.variable = Profile::PiecewiseLinear {
                    samples: (0..BIG).map(|i| (i as f64 * 1e-3, 1.0)).collect(),
                }
            });
            new_refused("trajectory of 1e6 waypoints", |p| {
                p.primary.trajectory = Some(Trajectory::Waypoints {
                    interpolation: Interpolation::Linear,
                    points: (0..BIG)
                        .map(|i| Waypoint {
                            t: i as f64 * 2e-3,
                            position: vec![0.6, 0.7],
                            rpy: None,
                        })
                        .collect(),
                })
            });
            new_refused("effort limits of 1e6", |p| {
                p.limits.effort = Some(EffortLimits::PerJoint(vec![10.0; BIG]))
            });
            new_refused("rate limits of 1e6", |p| {
                p.limits.rate = Some(JointValues::PerJoint(vec![10.0; BIG]))
            });
            new_refused("primary target of 1e6", |p| p.primary.target = vec![0.5; BIG]);
            let mut ctl = controller();
            assert!(ctl.set_stiffness(2, StiffnessCommand::Joint(vec![1.0; BIG])).is_err());
            assert!(ctl.set_null_target(&vec![0.0; BIG], &vec![0.0; BIG]).is_err());
        });
    });
    c("gain_to_matrix_huge_dimension_refused", || {
        // Gain::to_matrix is public: a dimension of 1e6 is 8 TB of matrix. It must be refused
        // (as a Diagonal of more than MAX_SAMPLES entries is), not allocated.
        let r = quickly("Gain::Isotropic(1).to_matrix(1e6)", 5.0, || {
            Gain::Isotropic(1.0).to_matrix(1_000_000).map(|m| m.nrows())
        });
        assert!(r.is_err(), "Gain::to_matrix(1e6) was accepted: {r:?}");
    });

    // --- Controller parameters: profiles, trajectories, limits, tank ------------------------
    c("ctl_piecewise_unsorted_and_duplicate_times", || {
        new_refused("piecewise samples with decreasing times", |p| {
            p.null_space.stiffness.variable = Profile::PiecewiseLinear {
                samples: vec![(0.0, 1.0), (0.5, 2.0), (0.2, 3.0)],
            }
        });
        new_refused("piecewise sample time NaN", |p| {
            p.null_space.stiffness.variable = Profile::PiecewiseLinear {
                samples: vec![(0.0, 1.0), (f64::NAN, 2.0)],
            }
        });
        // Duplicate times (a jump of 8 N m/rad at 5 ms) are accepted: the tank must pay for it
        // like any variation. RK4 reference engine: S_o never rises in a step.
        let model = model4();
        let mut p = params4();
        p.null_space.stiffness.variable = Profile::PiecewiseLinear {
            samples: vec![(0.0, 0.0), (0.005, 0.0), (0.005, 8.0), (0.005, -8.0), (1.0, 8.0)],
        };
        let ctl = Controller::new(model.clone(), p, &q0()).expect("duplicate times are accepted");
        let mut sim = ReferenceSimulator::new(ctl, &q0(), &[0.3, -0.2, 0.1, 0.0]).unwrap();
        let mut prev = None;
        let mut worst = f64::NEG_INFINITY;
        for _ in 0..100 {
            let s = sim.step(DT).expect("a reference step");
            let e = s.control.total_energy;
            assert!(e.is_finite());
            if let Some(p) = prev {
                worst = worst.max(e - p);
            }
            prev = Some(e);
        }
        assert!(worst <= 1e-8, "the profile's jump made energy: S_o rose by {worst} J in a step");
    });
    c("ctl_trajectory_shapes", || {
        // One waypoint: accepted, the target holds; decreasing / equal / too close times and
        // wrong lengths refused.
        let mut ctl = controller_with(|p| {
            p.primary.trajectory = Some(Trajectory::Waypoints {
                interpolation: Interpolation::MinimumJerk,
                points: vec![Waypoint {
                    t: 0.5,
                    position: vec![0.6, 0.7],
                    rpy: None,
                }],
            })
        });
        let mut h = Vec::new();
        history(&mut ctl, 0..20, &mut h);
        own_state_accepted("one waypoint", &mut ctl);
        let wp = |t: f64| Waypoint {
            t,
            position: vec![0.6, 0.7],
            rpy: None,
        };
        for (what, pts) in [
            ("decreasing times", vec![wp(1.0), wp(0.5)]),
            ("equal times", vec![wp(1.0), wp(1.0)]),
            ("times 1e-4 apart", vec![wp(1.0), wp(1.0001)]),
            ("no waypoint", vec![]),
        ] {
            new_refused(what, |p| {
                p.primary.trajectory = Some(Trajectory::Waypoints {
                    interpolation: Interpolation::Linear,
                    points: pts,
                })
            });
        }
        new_refused("waypoint with 3 coordinates", |p| {
            p.primary.trajectory = Some(Trajectory::Waypoints {
                interpolation: Interpolation::Linear,
                points: vec![Waypoint {
                    t: 0.0,
                    position: vec![0.6, 0.7, 0.0],
                    rpy: None,
                }],
            })
        });
        new_refused("joint waypoint of 3 for 4 joints", |p| {
            p.null_space.trajectory = Some(JointTrajectory::Waypoints {
                interpolation: Interpolation::Linear,
                points: vec![JointWaypoint { t: 0.0, q: vec![0.0; 3] }],
            })
        });
        new_refused("joint waypoints decreasing", |p| {
            p.null_space.trajectory = Some(JointTrajectory::Waypoints {
                interpolation: Interpolation::Linear,
                points: vec![JointWaypoint { t: 1.0, q: vec![0.0; 4] }, JointWaypoint { t: 0.0, q: vec![0.0; 4] }],
            })
        });
        new_refused("circle of period 0", |p| {
            p.primary.trajectory = Some(Trajectory::Circle {
                center: [0.5, 0.5, 0.0],
                radius: 0.1,
                normal: [0.0, 0.0, 1.0],
                period: 0.0,
                phase: 0.0,
                start: 0.0,
                ramp: 0.0,
            })
        });
    });
    c("ctl_torque_limits_hostile", || {
        for (what, l) in [
            (
                "effort 0",
                TorqueLimits {
                    effort: Some(EffortLimits::Uniform(0.0)),
                    ..Default::default()
                },
            ),
            (
                "effort −0",
                TorqueLimits {
                    effort: Some(EffortLimits::Uniform(-0.0)),
                    ..Default::default()
                },
            ),
            (
                "effort NaN",
                TorqueLimits {
                    effort: Some(EffortLimits::PerJoint(vec![1.0, f64::NAN, 1.0, 1.0])),
                    ..Default::default()
                },
            ),
            (
                "effort 5e-324 per joint of 3",
                TorqueLimits {
                    effort: Some(EffortLimits::PerJoint(vec![5e-324; 3])),
                    ..Default::default()
                },
            ),
            (
                "rate −1",
                TorqueLimits {
                    rate: Some(JointValues::Uniform(-1.0)),
                    ..Default::default()
                },
            ),
            (
                "rate inf",
                TorqueLimits {
                    rate: Some(JointValues::PerJoint(vec![f64::INFINITY; 4])),
                    ..Default::default()
                },
            ),
            (
                "rate 1e300",
                TorqueLimits {
                    rate: Some(JointValues::Uniform(1e300)),
                    ..Default::default()
                },
            ),
        ] {
            new_refused(what, |p| p.limits = l);
        }
        // A subnormal effort limit (valid: > 0): the arm is barely actuated, every Ok finite,
        // the settlement keeps the tank in its bounds.
        let mut ctl = controller_with(|p| p.limits.effort = Some(EffortLimits::Uniform(5e-324)));
        let mut h = Vec::new();
        history(&mut ctl, 0..30, &mut h);
        let tp = ctl.tank_params().clone();
        let e = ctl.state().tank.energy[0];
        assert!(
            (tp.s_min..=tp.s_max).contains(&e),
            "tank {e} J outside [{}, {}]",
            tp.s_min,
            tp.s_max
        );
        own_state_accepted("effort 5e-324", &mut ctl);
    });
    c("ctl_tank_params_hostile", || {
        for (what, f) in [
            (
                "s_min > s_max",
                (|t: &mut TankParams| {
                    t.s_min = 50.0;
                    t.s_max = 40.0;
                }) as fn(&mut TankParams),
            ),
            ("band 0", |t| t.band = 0.0),
            ("band −0", |t| t.band = -0.0),
            ("band NaN", |t| t.band = f64::NAN),
            ("s_max = s_min + band", |t| t.s_max = t.s_min + t.band),
            ("kappa −0.1", |t| t.kappa = [-0.1, 0.8]),
            ("kappa 1 + ε", |t| t.kappa = [0.8, 1.0 + f64::EPSILON]),
            ("kappa NaN", |t| t.kappa = [f64::NAN, 0.8]),
            ("initial above s_max", |t| t.initial = 40.000001),
            ("s_max 1e9(1+ε)", |t| t.s_max = 1e9 * (1.0 + f64::EPSILON)),
            ("taper width 0", |t| t.empty = EmptyTank::Taper { width: 0.0 }),
            ("taper width NaN", |t| t.empty = EmptyTank::Taper { width: f64::NAN }),
            ("taper width reaching s_max", |t| t.empty = EmptyTank::Taper { width: 39.5 }),
        ] {
            new_refused(what, |p| f(&mut p.tank));
        }
        // Just inside: a subnormal band and s_min, κ at its ends: accepted and finite.
        let mut ctl = controller_with(|p| {
            p.tank.s_min = 5e-324;
            p.tank.band = 5e-324;
            p.tank.kappa = [0.0, 1.0];
        });
        let mut h = Vec::new();
        history(&mut ctl, 0..30, &mut h);
        own_state_accepted("subnormal s_min and band", &mut ctl);
    });
    c("ctl_collision_detection_hostile", || {
        for (what, cd) in [
            (
                "threshold NaN",
                CollisionDetection {
                    threshold: f64::NAN,
                    reaction: None,
                },
            ),
            (
                "threshold 0",
                CollisionDetection {
                    threshold: 0.0,
                    reaction: None,
                },
            ),
            (
                "threshold −1",
                CollisionDetection {
                    threshold: -1.0,
                    reaction: None,
                },
            ),
            (
                "threshold 1e300",
                CollisionDetection {
                    threshold: 1e300,
                    reaction: None,
                },
            ),
            (
                "reaction Brake inf",
                CollisionDetection {
                    threshold: 5.0,
                    reaction: Some(FaultReaction::Brake { damping: f64::INFINITY }),
                },
            ),
        ] {
            new_refused(what, |p| {
                p.observer_gain = Some(200.0);
                p.collision = Some(cd);
            });
        }
        new_refused("observer gain 1e6(1+ε)", |p| p.observer_gain = Some(1e6 * (1.0 + f64::EPSILON)));
        new_refused("observer gain −0", |p| p.observer_gain = Some(-0.0));
    });

    // --- Controller: set_params ----------------------------------------------------------
    c("ctl_set_params_own_params_is_a_no_op", || {
        // set_params with exactly the parameters the controller runs with must change nothing:
        // the history with it equals the history without it, bit for bit.
        let build = || controller_with(with_rotation);
        let mut a = build();
        let mut ha = Vec::new();
        history(&mut a, 0..10, &mut ha);
        let p = a.params().clone();
        a.set_params(p).expect("the controller's own parameters");
        history(&mut a, 10..30, &mut ha);
        let mut b = build();
        let mut hb = Vec::new();
        history(&mut b, 0..30, &mut hb);
        assert_same_bits("the history with set_params(own params) against the history alone", &ha, &hb);
    });
    c("ctl_set_params_keeps_plant_acceleration", || {
        // After set_params(own params) the last evaluation is still the controller's: the
        // plant acceleration it gave before must still be given, equal.
        let mut a = controller();
        let mut h = Vec::new();
        history(&mut a, 0..10, &mut h);
        let mut before = DVector::zeros(4);
        a.plant_acceleration(None, &mut before).expect("after a step");
        let p = a.params().clone();
        a.set_params(p).expect("own params");
        let mut after = DVector::zeros(4);
        let r = a.plant_acceleration(None, &mut after);
        assert!(r.is_ok(), "plant_acceleration refused after set_params(own params): {r:?}");
        assert_same_bits("plant acceleration", after.as_slice(), before.as_slice());
    });
    c("ctl_set_params_observer_gain_change_takes_effect", || {
        // set_params accepts a new observer gain (and params() reports it): the observer must
        // then run with it. Two controllers with K_O = 200/s; at step 10 one gets K_O = 20/s
        // by set_params, the other its own parameters again. Their estimates must differ.
        let build = || controller_with(|p| p.observer_gain = Some(200.0));
        let (mut a, mut b) = (build(), build());
        let (mut ha, mut hb) = (Vec::new(), Vec::new());
        history(&mut a, 0..10, &mut ha);
        history(&mut b, 0..10, &mut hb);
        let mut pa = a.params().clone();
        pa.observer_gain = Some(20.0);
        a.set_params(pa).expect("a valid observer gain");
        assert_eq!(a.params().observer_gain, Some(20.0));
        let pb = b.params().clone();
        b.set_params(pb).expect("own params");
        history(&mut a, 10..30, &mut ha);
        history(&mut b, 10..30, &mut hb);
        let (ra, rb) = (&a.diagnostics().external_torque_estimate, &b.diagnostics().external_torque_estimate);
        assert_ne!(
            ra,
            rb,
            "set_params(observer_gain 200 → 20) was accepted but the observer still runs with 200/s: estimates identical ({:?})",
            ra.as_slice()
        );
    });
    c("ctl_set_params_toggle_tank_enabled", || {
        // Tank on → off → on again: every Ok finite, the tank frozen while off, within bounds.
        let mut ctl = controller();
        let mut h = Vec::new();
        history(&mut ctl, 0..10, &mut h);
        let mut off = ctl.params().clone();
        off.tank.enabled = false;
        ctl.set_params(off).expect("tank off");
        let frozen = ctl.state().tank.energy;
        history(&mut ctl, 10..20, &mut h);
        assert_eq!(ctl.state().tank.energy, frozen, "the tank moved while off");
        let mut narrow = ctl.params().clone();
        narrow.tank.enabled = true;
        narrow.tank.s_max = 5.0;
        narrow.tank.initial = 1.0;
        if frozen[0] > 5.0 {
            assert!(
                ctl.set_params(narrow).is_err(),
                "re-enabled with bounds that exclude the tank's {} J",
                frozen[0]
            );
        }
        let mut on = ctl.params().clone();
        on.tank.enabled = true;
        ctl.set_params(on).expect("tank on again");
        history(&mut ctl, 20..40, &mut h);
        let tp = ctl.tank_params().clone();
        let e = ctl.state().tank.energy[0];
        assert!((tp.s_min..=tp.s_max).contains(&e));
        own_state_accepted("tank toggled", &mut ctl);
    });
    c("ctl_set_state_non_unit_orientation_refused", || {
        // set_primary_target refuses a rotation whose quaternion is not of unit norm;
        // set_state must refuse such an internal orientation too (it is restored verbatim).
        refused_unchanged(
            "internal orientation of norm 1e3",
            || controller_with(with_rotation),
            |c| {
                let mut s = c.state().clone();
                s.primary_orientation *= 1e3;
                r(c.set_state(&s))
            },
        );
    });
    c("ctl_evaluate_state_of_another_controller", || {
        // The state of a Panda controller (7 joints) and of a 4R controller with a per-level
        // tank: refused, nothing changed.
        let p = panda();
        let q7 = [0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8];
        let mut pp = ControllerParams::default();
        pp.null_space.target = q7.to_vec();
        let (x, mut d) = (q7, Data::new(&p));
        passive_impedance::dynamics::forward_kinematics(&p, &mut d, &x, None).unwrap();
        let tip = d.tip_placement().translation.vector;
        pp.primary.target = vec![tip.x, tip.y, tip.z];
        let other = Controller::new(p, pp, &q7).unwrap();
        let foreign = other.state().clone();
        let (t, q, qd) = mid();
        refused_unchanged("evaluate with a Panda's state", controller, |c| {
            r(c.evaluate(t, &q, &qd, &foreign, FlowScales::ONE))
        });
        refused_unchanged("set_state with a Panda's state", controller, |c| r(c.set_state(&foreign)));
    });

    // --- Controller: streamed targets and reachable states -----------------------------------
    c("ctl_null_target_far_beyond_joint_limits_own_state", || {
        // Controller::new accepts a null-space target of 999 rad (|x| ≤ MAX_POSITION) on a joint
        // limited to ±6.28 rad; its own set_state then refuses the state it holds.
        let ctl = Controller::new(
            model4(),
            {
                let mut p = params4();
                p.null_space.target = vec![999.0, 0.0, 0.0, 0.0];
                p
            },
            &q0(),
        );
        match ctl {
            Err(e) => eprintln!("refused at new: {e}"),
            Ok(mut c) => own_state_accepted("null target 999 rad", &mut c),
        }
    });
    c("ctl_set_null_target_1e3_tank_off_own_state", || {
        // set_null_target accepts q_d = 1e3 rad (the bound) on ±6.28 rad joints; with the tank
        // off the internal target follows it; the state must stay one set_state accepts.
        let mut ctl = controller_with(|p| p.tank.enabled = false);
        // A joint target beyond the joint's limits ± 1 rad is refused like a measurement.
        assert!(
            ctl.set_null_target(&[1e3, 0.0, 0.0, 0.0], &[0.0; 4]).is_err(),
            "a joint target of 1e3 rad was accepted"
        );
        ctl.set_null_target(&[6.5, 0.0, 0.0, 0.0], &[0.0; 4])
            .expect("within the limits ± 1 rad");
        run_at_rest(&mut ctl, 0, 2000);
        own_state_accepted("null target 1e3 rad, tank off", &mut ctl);
    });
    c("ctl_streamed_velocity_1e6_tank_off_own_state", || {
        // PoseCommand::validate accepts velocities up to 1e6 m/s. With the tank off the
        // internal target moves 1e3 m per period: the controller must refuse the command or
        // keep a state within its own bounds (±MAX_POSITION).
        let mut ctl = controller_with(|p| p.tank.enabled = false);
        let mut cmd = pose_command(Vector3::new(0.6, 0.7, 0.0));
        cmd.velocity = Vector3::new(1e6, 0.0, 0.0);
        assert!(
            ctl.set_primary_target(PoseCommand {
                velocity: Vector3::new(1e6 * (1.0 + f64::EPSILON), 0.0, 0.0),
                ..cmd
            })
            .is_err()
        );
        if let Err(e) = ctl.set_primary_target(cmd) {
            eprintln!("refused: {e}");
            return;
        }
        run_at_rest(&mut ctl, 0, 50);
        own_state_accepted("velocity 1e6, tank off", &mut ctl);
        let s = ctl.state().clone();
        let (t, q, qd) = mid();
        let e = ctl.evaluate(t, &q, &qd, &s, FlowScales::ONE).map(|_| ());
        assert!(e.is_ok(), "evaluate refuses the controller's own state: {e:?}");
    });
    c("ctl_streamed_velocity_1e6_tank_on_bounded", || {
        // The same command with the tank on: the tank pays, the internal target lags; every
        // Ok finite, the tank within its bounds, the state restorable.
        let mut ctl = controller();
        let mut cmd = pose_command(Vector3::new(0.6, 0.7, 0.0));
        cmd.velocity = Vector3::new(1e6, -1e6, 1e6);
        cmd.angular_velocity = Vector3::new(1e6, 1e6, -1e6);
        // Beyond the commanded-speed bound: refused, and the controller unchanged.
        assert!(ctl.set_primary_target(cmd).is_err(), "a target at 1e6 m/s was accepted");
        cmd.velocity = Vector3::new(100.0, -100.0, 100.0);
        cmd.angular_velocity = Vector3::new(100.0, 100.0, -100.0);
        ctl.set_primary_target(cmd).expect("within the bounds");
        run_at_rest(&mut ctl, 0, 500);
        let tp = ctl.tank_params().clone();
        let e = ctl.state().tank.energy[0];
        assert!((tp.s_min..=tp.s_max).contains(&e), "tank {e}");
        own_state_accepted("velocity 1e6, tank on", &mut ctl);
    });
    c("ctl_streamed_fast_target_paid_by_the_tank", || {
        // The arm held at rest (q fixed, q̇ = 0: no external work, no motion), tank on, a target
        // streamed at up to MAX_TARGET_SPEED. Known limit (documented): the internal target's
        // discrete move stores ½(ν h)ᵀK(ν h) beyond the first-order flow the tank pays ahead,
        // and an empty tank cannot pay it at the next sample. The contract that holds: every
        // rise of S_o is reported as unpaid energy (S_o − unpaid never rises), never silent.
        let mut report = Vec::new();
        let mut worst_all = 0.0f64;
        for v in [1e-2, 1e1, 1e2, 1e4, 1e6] {
            let mut ctl = controller_with(|p| {
                p.primary.stiffness = Stiffness::constant(100.0);
                p.null_space.stiffness = Stiffness::constant(20.0);
            });
            let mut cmd = pose_command(Vector3::new(0.6, 0.7, 0.0));
            cmd.velocity = Vector3::new(v, -v, 0.0);
            match ctl.set_primary_target(cmd) {
                // Beyond the commanded-speed bound (limits::MAX_TARGET_SPEED): refused.
                Err(_) if v > passive_impedance::limits::MAX_TARGET_SPEED => continue,
                r => r.expect("within the bounds"),
            }
            let q = q0();
            let (mut prev, mut worst, mut rise) = (None, 0.0f64, 0.0f64);
            for k in 0..300 {
                let d = ctl.step(k as f64 * DT, &q, &[0.0; 4], DT).expect("a step at rest");
                let (e, u) = (d.total_energy, d.unpaid_energy);
                if let Some((p, pu)) = prev {
                    rise = rise.max(e - p);
                    worst = worst.max((e - u) - (p - pu));
                }
                prev = Some((e, u));
            }
            report.push(format!(
                "v = {v:e} m/s: S_o rose by up to {rise:.3e} J in a step, S_o − unpaid by {worst:.3e} J, tank {:.3} J, lag {:.3e} m, unpaid {:.3e} J",
                ctl.diagnostics().tank_energy,
                ctl.diagnostics().target_lag,
                ctl.diagnostics().unpaid_energy
            ));
            worst_all = worst_all.max(worst);
        }
        for l in &report {
            eprintln!("{l}");
        }
        assert!(
            worst_all <= 1e-9,
            "a streamed target made energy not reported as unpaid:\n{}",
            report.join("\n")
        );
    });
    c("ctl_circle_faster_than_the_command_bound", || {
        // A circle of radius 500 m, one turn per ms, passes Trajectory::validate: its command
        // moves at 3.1e6 m/s, beyond the 1e6 m/s PoseCommand::validate allows a streamed one.
        // Tank off: refused, or the controller keeps a state within its own bounds.
        let ctl = Controller::new(
            model4(),
            {
                let mut p = params4();
                p.tank.enabled = false;
                p.primary.trajectory = Some(Trajectory::Circle {
                    center: [0.0, 0.0, 0.0],
                    radius: 500.0,
                    normal: [0.0, 0.0, 1.0],
                    period: 1e-3,
                    phase: 0.0,
                    start: 0.0,
                    ramp: 0.0,
                });
                p
            },
            &q0(),
        );
        let mut ctl = match ctl {
            Err(e) => return eprintln!("refused: {e}"),
            Ok(c) => c,
        };
        let v = ctl.primary_command(0.25e-3).velocity.norm();
        eprintln!("the circle's commanded speed: {v:e} m/s");
        run_at_rest(&mut ctl, 0, 50);
        own_state_accepted("circle of 500 m per ms, tank off", &mut ctl);
    });

    // (The tank's debit/credit, TankParams' level helpers and JointTrajectory::at are no
    // longer public: nothing to probe there.)
    // --- The model, the dynamics -----------------------------------------------------------
    c("dynamics_ok_results_finite_huge_velocity", || {
        // Finite but huge q̇, q̈, τ: each function returns Err or a finite result (1e200 rad/s
        // makes ½q̇ᵀMq̇ = inf).
        let m = RobotModel::planar_4r();
        dynamics_ok_finite("q̇ = 1e200", &m, &q0(), &[1e200; 4], &[0.0; 4], &[0.0; 4]);
    });
    c("dynamics_ok_results_finite_huge_acceleration", || {
        let m = RobotModel::planar_4r();
        dynamics_ok_finite("q̈ = 1e308, τ = 1e308", &m, &q0(), &[0.0; 4], &[1e308; 4], &[1e308; 4]);
    });
    c("dynamics_ok_results_finite_huge_position", || {
        // q = 1e300 rad is finite: sin and cos are fine, so should be every result.
        let m = RobotModel::planar_4r();
        dynamics_ok_finite("q = 1e300", &m, &[1e300, -1e300, 1e300, 1e300], &[0.1; 4], &[0.1; 4], &[0.1; 4]);
    });
    c("dynamics_data_of_another_model_same_size", || {
        // A Data made for another 4-joint model (other link lengths): accepted (it is only a
        // workspace) and giving exactly what a fresh Data gives.
        use passive_impedance::dynamics as dy;
        let m = RobotModel::planar_4r();
        let other = planar_model(4, 0.1, 3.0);
        let mut foreign = Data::new(&other);
        dy::compute_all_terms(&other, &mut foreign, &[0.3; 4], &[1.0; 4]).unwrap();
        let mut own = Data::new(&m);
        let (q, qd) = benign(0.01);
        let a = dy::mass_matrix(&m, &mut foreign, &q).unwrap().clone();
        let b = dy::mass_matrix(&m, &mut own, &q).unwrap().clone();
        assert_same_bits("M with a foreign workspace", a.as_slice(), b.as_slice());
        let a = dy::nonlinear_effects(&m, &mut foreign, &q, &qd).unwrap().clone();
        let b = dy::nonlinear_effects(&m, &mut own, &q, &qd).unwrap().clone();
        assert_same_bits("C q̇ + g with a foreign workspace", a.as_slice(), b.as_slice());
    });
    c("data_accessors_out_of_range", || {
        // Data::body_placement and frame_placement are public and take indices: out of range,
        // they must not panic.
        let m = RobotModel::planar_4r();
        let d = Data::new(&m);
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (d.body_placement(4), d.frame_placement(&m, 99))));
        assert!(
            result.is_ok(),
            "Data::body_placement(4) / frame_placement(99) on the 4R arm panicked"
        );
    });
    c("model_new_inertia_violating_triangle_inequality", || {
        // from_urdf_str refuses principal moments that violate the triangle inequality (no
        // rigid body has them); RobotModel::new must refuse them too.
        let (j, mut b, f) = planar_parts(4, 0.5, 0.5);
        b[1].inertia = Matrix3::from_diagonal(&Vector3::new(1.0, 0.0, 0.0));
        match RobotModel::new("triangle", j, b, f, "ee", Vector3::new(0.0, -9.81, 0.0)) {
            Ok(_) => panic!("RobotModel::new accepted the principal moments (1, 0, 0), which from_urdf_str refuses"),
            Err(e) => eprintln!("refused: {e}"),
        }
    });
    c("model_33_and_32_joints", || {
        let (j, b, f) = planar_parts(33, 0.1, 1.0);
        assert!(
            RobotModel::new("long", j, b, f, "ee", Vector3::new(0.0, -9.81, 0.0)).is_err(),
            "33 joints accepted"
        );
        let m = planar_model(32, 0.1, 1.0);
        let q: Vec<f64> = (0..32).map(|i| if i == 0 { -1.4 } else { 0.05 }).collect();
        dynamics_ok_finite("32R", &m, &q, &[0.5; 32], &[0.5; 32], &[0.5; 32]);
    });
    c("urdf_origin_1e200_dynamics_finite", || {
        // "Finite numbers everywhere": 1e200 m is finite. Either refused at load, or every
        // dynamics result at q = 0 is finite (the body at 1e200 m has M ~ m·(1e200)² = inf).
        let u = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/planar_4r.urdf")).unwrap();
        let hostile = u.replacen(
            r#"<origin xyz="0.5 0 0" rpy="0 0 0"/>"#,
            r#"<origin xyz="1e200 0 0" rpy="0 0 0"/>"#,
            1,
        );
        assert_ne!(u, hostile, "the fixture changed");
        match RobotModel::from_urdf_str(&hostile, "ee", "hostile.urdf") {
            Err(e) => eprintln!("refused: {e}"),
            Ok(m) => {
                let m = m.with_gravity(Vector3::new(0.0, -9.81, 0.0)).unwrap();
                dynamics_ok_finite("origin 1e200 m", &m, &[0.0; 4], &[1.0; 4], &[0.0; 4], &[0.0; 4]);
            }
        }
    });
    c("urdf_adversarial_snippets", || {
        let robot = |body: &str| format!(r#"<?xml version="1.0"?><robot name="r">{body}</robot>"#);
        let laughs = format!(
            "<?xml version=\"1.0\"?><!DOCTYPE lolz [<!ENTITY lol \"lol\">{}]><robot name=\"r\">&lol9;</robot>",
            (1..10)
                .map(|i| format!(
                    "<!ENTITY lol{i} \"{}\">",
                    format!("&lol{};", if i == 1 { String::new() } else { (i - 1).to_string() }).repeat(10)
                ))
                .collect::<String>()
        );
        let deep = robot(&format!(
            "<link name=\"a\">{}{}</link>",
            "<visual>".repeat(100_000),
            "</visual>".repeat(100_000)
        ));
        let nan_mass = robot(
            r#"<link name="a"><inertial><mass value="nan"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>"#,
        );
        let huge_exp = robot(
            r#"<link name="a"><inertial><mass value="1e999"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>"#,
        );
        let neg_inertia = robot(
            r#"<link name="a"><inertial><mass value="1"/><inertia ixx="-1" ixy="0" ixz="0" iyy="-1" iyz="0" izz="-1"/></inertial></link>"#,
        );
        let long_number = robot(&format!(
            r#"<link name="a"><inertial><mass value="1{}"/></inertial></link>"#,
            "0".repeat(500_000)
        ));
        for (what, xml) in [
            ("billion laughs", laughs),
            ("nesting 1e5", deep),
            ("mass NaN", nan_mass),
            ("mass 1e999", huge_exp),
            ("negative inertia", neg_inertia),
            ("a number of 5e5 digits", long_number),
        ] {
            let r = quickly(what, 5.0, || RobotModel::from_urdf_str(&xml, "a", "hostile.urdf"));
            assert!(r.is_err(), "{what}: accepted");
            eprintln!("{what}: refused: {}", r.unwrap_err());
        }
    });
    c("urdf_30000_fixed_links_and_40000_links", || {
        // A chain of 30,000 fixed links behind two revolute joints loads in bounded time (the
        // fixed links are merged without recursion); 40,000 links with 4 elements each exceed
        // MAX_XML_ELEMENTS and are refused before urdf-rs parses them.
        let chain = |fixed: usize| {
            let mut u = String::from(r#"<robot name="long"><link name="l0"/>"#);
            let lim = r#"<limit lower="-3" upper="3" effort="10" velocity="1"/>"#;
            let inertial = r#"<inertial><mass value="0.1"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>"#;
            for i in 1..=2 {
                u.push_str(&format!(
                    r#"<link name="l{i}">{inertial}</link><joint name="j{i}" type="revolute"><parent link="l{}"/><child link="l{i}"/><origin xyz="0.1 0 0"/><axis xyz="0 0 1"/>{lim}</joint>"#,
                    i - 1
                ));
            }
            for i in 3..3 + fixed {
                u.push_str(&format!(
                    r#"<link name="l{i}"/><joint name="j{i}" type="fixed"><parent link="l{}"/><child link="l{i}"/></joint>"#,
                    i - 1
                ));
            }
            u.push_str("</robot>");
            (u, format!("l{}", 2 + fixed))
        };
        let (u, tip) = chain(30_000);
        let m = quickly("30,000 fixed links", 15.0, || RobotModel::from_urdf_str(&u, &tip, "long.urdf"));
        match m {
            Ok(m) => assert_eq!(m.nq(), 2),
            Err(e) => eprintln!("30,000 fixed links refused: {e}"),
        }
        let (u, tip) = chain(60_000);
        let r = quickly("60,000 fixed links", 5.0, || RobotModel::from_urdf_str(&u, &tip, "long.urdf"));
        assert!(r.is_err(), "240,000 elements accepted");
    });

    // --- Scenes from strings ------------------------------------------------------------------
    c("scene_load_str_hostile_ron", || {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
        let text = std::fs::read_to_string(dir.join("push.ron")).unwrap();
        let path = dir.join("hostile.ron");
        let deep = format!("dt: {}0.001{},", "[".repeat(100_000), "]".repeat(100_000));
        let many = format!("dt: 0.001, extra: [{}],", "0,".repeat(1_000_000));
        let long_name = format!("name: \"{}\",", "a".repeat(3 << 20));
        for (what, from, to) in [
            ("dt nested 1e5 deep", "dt: 0.001,", deep.as_str()),
            ("an unknown field of 1e6 entries", "dt: 0.001,", many.as_str()),
            ("dt 1e999", "dt: 0.001,", "dt: 1e999,"),
            ("dt NaN", "dt: 0.001,", "dt: NaN,"),
            ("dt 5e-324", "dt: 0.001,", "dt: 5e-324,"),
            ("duration 1e300", "duration: 6.0,", "duration: 1e300,"),
            ("a name of 3 MiB", "name: \"push\",", long_name.as_str()),
            ("a NUL in the name", "name: \"push\",", "name: \"pu\\u{0}sh\","),
        ] {
            let hostile = text.replacen(from, to, 1);
            assert_ne!(hostile, text, "{what}: the fixture changed");
            let r = quickly(what, 5.0, || Scene::load_str(&hostile, &path).map(|_| ()));
            match r {
                Ok(()) => panic!("{what}: accepted"),
                Err(e) => {
                    let s = e.to_string();
                    assert!(!s.contains('\n'), "{what}: the error is not one line");
                    eprintln!("{what}: ({} bytes) {}", s.len(), s.chars().take(160).collect::<String>());
                }
            }
        }
    });
    c("scene_check_in_code_extremes", || {
        let loaded = Scene::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push.ron")).unwrap();
        for (what, f) in [
            (
                "dt 1e-6 for 1e7 s (1e13 periods)",
                (|s: &mut Scene| {
                    s.dt = 1e-6;
                    s.duration = 1e7;
                }) as fn(&mut Scene),
            ),
            ("duration NaN", |s| s.duration = f64::NAN),
            ("duration −0", |s| s.duration = -0.0),
            ("dt subnormal", |s| s.dt = 5e-324),
        ] {
            let mut s = loaded.scene.clone();
            f(&mut s);
            let r = quickly(what, 5.0, || s.check(&loaded.path).map(|l| l.steps));
            assert!(r.is_err(), "{what}: accepted ({r:?} steps)");
        }
    });

    // --- Engines -----------------------------------------------------------------------------
    c("obstacle_pose_at_nan", || {
        // Obstacle::pose_at is public: at t = NaN a scripted obstacle must not panic.
        let o = scripted_ball(&[(0.0, [1.0, 1.0, 0.0]), (1.0, [2.0, 1.0, 0.0])]);
        let p = std::panic::catch_unwind(|| o.pose_at(f64::NAN));
        assert!(p.is_ok(), "Obstacle::pose_at(NaN) panicked");
    });
    c("reference_simulator_new_refuses_nan_state", || {
        // ReferenceSimulator::new checks the lengths of q0, q̇0; a NaN or a speed beyond the
        // controller's bound must be refused there too (not accepted and stepped with).
        for (what, q, qd) in [
            ("q0 NaN", vec![f64::NAN, 0.0, 0.0, 0.0], vec![0.0; 4]),
            ("qd0 1e4", q0(), vec![1e4, 0.0, 0.0, 0.0]),
        ] {
            match ReferenceSimulator::new(controller(), &q, &qd) {
                Err(e) => eprintln!("{what}: refused: {e}"),
                Ok(sim) => panic!(
                    "{what}: ReferenceSimulator::new accepted it (q = {:?}, q̇ = {:?})",
                    sim.q().as_slice(),
                    sim.qd().as_slice()
                ),
            }
        }
    });
    c("sim_nan_gravity", || {
        sim_refused_or_finite(
            "RapierSim::new with gravity NaN",
            Vector3::new(f64::NAN, f64::NAN, f64::NAN),
            Timing { dt: DT, substeps: 1 },
        )
    });
    c("sim_timing_dt_nan", || {
        sim_refused_or_finite(
            "Timing { dt: NaN }",
            Vector3::new(0.0, -9.81, 0.0),
            Timing { dt: f64::NAN, substeps: 1 },
        )
    });
    c("sim_timing_dt_1e300", || {
        sim_refused_or_finite(
            "Timing { dt: 1e300 }",
            Vector3::new(0.0, -9.81, 0.0),
            Timing { dt: 1e300, substeps: 1 },
        )
    });
    c("sim_timing_substeps_usize_max_no_hang", || {
        // MAX_SUBSTEPS is 100; Timing { substeps: usize::MAX } must be refused, not run.
        let mut s = match RapierSim::new(
            Vector3::new(0.0, -9.81, 0.0),
            Timing {
                dt: DT,
                substeps: usize::MAX,
            },
            4,
        ) {
            Ok(s) => s,
            Err(e) => return eprintln!("refused: {e}"),
        };
        if let Err(e) = s.add_arm(arm_spec([0.0; 3])) {
            return eprintln!("refused: {e}");
        }
        quickly("one period of usize::MAX substeps", 10.0, || s.step());
    });

    // --- The plugin: target commands ---------------------------------------------------------
    c("plugin_target_half_invalid_not_applied", || {
        // A TargetCommand whose primary target is valid but whose null target has the wrong
        // length is refused (reported): none of it may be applied.
        let cmd = TargetCommand {
            primary: Some(pose_command(Vector3::new(0.4, 0.9, 0.0))),
            null: Some((vec![0.0; 3], vec![0.0; 3])),
        };
        let (a, b, e) = edited_run(
            25,
            10,
            move |w, e| {
                w.entity_mut(e).insert(cmd.clone());
            },
            |_, _, _| {},
        );
        a.assert_message(Some(e), "half-invalid TargetCommand");
        assert_arm_sane(a.world(), e, "half-invalid");
        assert_same_bits(
            "the arm against the run without the refused command (its primary part was applied)",
            &arm_bits(a.world(), e),
            &arm_bits(b.world(), e),
        );
    });
    c("plugin_target_nan_then_valid_every_frame", || {
        // Every frame a NaN command, then (next frame) the valid one: the NaN ones are reported
        // and never applied, so the arm runs as with the valid command alone.
        let valid = TargetCommand {
            primary: Some(pose_command(Vector3::new(0.5, 0.8, 0.0))),
            null: None,
        };
        let nan = TargetCommand {
            primary: Some(pose_command(Vector3::new(f64::NAN, 0.8, 0.0))),
            null: None,
        };
        let mut a = Harness::new(plugin_config());
        let mut b = Harness::new(plugin_config());
        let e = a.spawn_arm(BASES[0]);
        b.spawn_arm(BASES[0]);
        a.run(5);
        b.run(5);
        b.world_mut().entity_mut(e).insert(valid.clone());
        for k in 0..30 {
            let cmd = if k % 2 == 0 { valid.clone() } else { nan.clone() };
            a.world_mut().entity_mut(e).insert(cmd);
            a.run(1);
            b.run(1);
        }
        a.assert_message(Some(e), "NaN target");
        assert!(a.world().get::<ArmFaulted>(e).is_none(), "a refused target faulted the arm");
        assert_arm_sane(a.world(), e, "NaN/valid stream");
        assert_same_bits(
            "the arm against the valid stream alone",
            &arm_bits(a.world(), e),
            &arm_bits(b.world(), e),
        );
    });

    // --- The plugin: hand forces ---------------------------------------------------------
    c("plugin_hand_forces_removed_stop_acting", || {
        // "HandForces are held while set": removing the component (the drag ends) must stop
        // the force, exactly as setting it to no forces does.
        let hand = HandForces(vec![passive_impedance::HandForce {
            body: 2,
            point: Vector3::new(0.2, 0.0, 0.0),
            force: Vector3::new(0.0, 20.0, 0.0),
        }]);
        let mut a = Harness::new(plugin_config());
        let mut b = Harness::new(plugin_config());
        let e = a.spawn_arm(BASES[0]);
        b.spawn_arm(BASES[0]);
        for h in [&mut a, &mut b] {
            h.run(3);
            h.world_mut().entity_mut(e).insert(hand.clone());
            h.run(10);
        }
        a.world_mut().entity_mut(e).remove::<HandForces>();
        b.world_mut().entity_mut(e).insert(HandForces(Vec::new()));
        a.run(10);
        b.run(10);
        let pf = a.world().get::<ArmSample>(e).unwrap().0.ledger.push_force;
        assert_eq!(
            pf,
            Vector3::zeros(),
            "the hand force still acts after HandForces was removed: push force {pf:?}"
        );
        assert_same_bits(
            "removed against emptied HandForces",
            &arm_bits(a.world(), e),
            &arm_bits(b.world(), e),
        );
    });
    c("plugin_hand_forces_toggled_every_frame", || {
        let hand = HandForces(vec![passive_impedance::HandForce {
            body: 3,
            point: Vector3::new(0.5, 0.0, 0.0),
            force: Vector3::new(5.0, -5.0, 0.0),
        }]);
        let (a, _b, e) = edited_run(
            60,
            5,
            |_, _| {},
            move |w, e, k| {
                if k % 2 == 0 {
                    w.entity_mut(e).insert(hand.clone());
                } else {
                    w.entity_mut(e).insert(HandForces(Vec::new()));
                }
            },
        );
        assert!(a.msgs.is_empty(), "valid hand forces were reported: {:?}", a.msgs);
        assert_arm_sane(a.world(), e, "toggled hand forces");
    });

    // --- The plugin: many arms, a long arm ---------------------------------------------------
    c("plugin_50_arms_at_one_base_run_as_alone", || {
        // Arms do not collide with each other: 50 arms spawned at once at the same base each
        // run bit for bit as one arm alone.
        let mut a = Harness::new(plugin_config());
        let arms: Vec<Entity> = (0..50).map(|_| a.spawn_arm(BASES[0])).collect();
        let mut b = Harness::new(plugin_config());
        let alone = b.spawn_arm(BASES[0]);
        a.run(20);
        b.run(20);
        assert!(a.msgs.is_empty(), "{:?}", a.msgs);
        let want = arm_bits(b.world(), alone);
        for (k, &e) in arms.iter().enumerate() {
            assert_same_bits(&format!("arm {k} of 50 against one alone"), &arm_bits(a.world(), e), &want);
        }
    });
    c("plugin_arm_of_32_joints", || {
        let model = Arc::new(planar_model(32, 0.1, 1.0));
        let q: Vec<f64> = (0..32).map(|i| if i == 0 { -1.4 } else { 0.05 }).collect();
        let mut d = Data::new(&model);
        passive_impedance::dynamics::forward_kinematics(&model, &mut d, &q, None).unwrap();
        let tip = d.tip_placement().translation.vector;
        let params = ControllerParams {
            primary: PrimaryTask {
                coordinates: vec![Coordinate::X, Coordinate::Y],
                target: vec![tip.x + 0.05, tip.y],
                stiffness: Stiffness::constant(50.0),
                damping: Gain::Isotropic(1.0),
                ..Default::default()
            },
            null_space: NullSpaceTask {
                target: q.clone(),
                stiffness: Stiffness::constant(1.0),
                damping: Gain::Isotropic(0.05),
                ..Default::default()
            },
            ..Default::default()
        };
        let mut h = Harness::new(plugin_config());
        let e = h
            .world_mut()
            .spawn((Arm::new(model), ArmControllerParams(params), InitialJointState::at_rest(q)))
            .id();
        h.run(50);
        let ke = arm_finite(h.world(), e, "32R arm");
        eprintln!(
            "32R arm: KE {ke} J, faulted: {:?}, messages {:?}",
            h.world().get::<ArmFaulted>(e),
            h.msgs
        );
        let mut links = h.world_mut().query::<&ArmLink>();
        assert_eq!(links.iter(h.world()).count(), 32);
        if let Some(f) = h.world().get::<ArmFaulted>(e) {
            h.assert_message(Some(e), &format!("32R arm faulted ({})", f.0));
        }
    });

    // --- The plugin: obstacles ---------------------------------------------------------------
    c("plugin_obstacle_teleported_900m_into_the_arm", || {
        // A kinematic box teleported from 900 m away onto the arm in one period (9e5 m/s):
        // no panic, everything finite; the energy it puts in is reported below.
        let mut h = Harness::new(plugin_config());
        let arm = h.spawn_arm(BASES[0]);
        let o = h
            .world_mut()
            .spawn((
                ObstacleCollider(Obstacle::fixed(
                    ObstacleShape::Cuboid {
                        half_extents: [0.1, 0.1, 0.1],
                    },
                    [0.0; 3],
                )),
                ObstaclePose(Isometry3::translation(900.0, 0.0, 0.0)),
            ))
            .id();
        h.run(5);
        let tip = h.world().get::<ArmSample>(arm).unwrap().0.control.primary_position;
        let before = arm_finite(h.world(), arm, "before");
        h.world_mut().get_mut::<ObstaclePose>(o).unwrap().0 = Isometry3::translation(tip.x - 0.3, tip.y, 0.0);
        let mut most = before;
        for _ in 0..30 {
            h.run(1);
            most = most.max(arm_finite(h.world(), arm, "after the teleport"));
        }
        let l = h.world().get::<ArmSample>(arm).unwrap().0.ledger.clone();
        eprintln!(
            "teleport 900 m: KE {before:.3} J before, at most {most:.3e} J after; contact work {:.3e} J, residual {:.3e} J; faulted: {:?}",
            l.external_work_contact,
            l.energy_residual,
            h.world().get::<ArmFaulted>(arm).map(|f| f.0.to_string())
        );
        assert!(most.is_finite(), "the arm's kinetic energy is {most}");
    });
    c("plugin_obstacle_collider_replaced_with_nan_script", || {
        // A scripted obstacle, built; then its ObstacleCollider replaced with one whose script
        // is NaN: never applied (the body stays finite), reported, the arm finite.
        let mut h = Harness::new(plugin_config());
        let arm = h.spawn_arm(BASES[0]);
        let o = h
            .world_mut()
            .spawn(ObstacleCollider(scripted_ball(&[(0.0, [3.0, 3.0, 0.0]), (10.0, [3.5, 3.0, 0.0])])))
            .id();
        h.run(5);
        assert!(h.world().get::<ObstacleBody>(o).is_some());
        let mut bad = scripted_ball(&[(0.0, [3.0, 3.0, 0.0]), (10.0, [3.5, 3.0, 0.0])]);
        bad.script[1].position = [f64::NAN, f64::NAN, 0.0];
        bad.script[0].t = f64::NAN;
        h.world_mut().entity_mut(o).insert(ObstacleCollider(bad));
        h.run(10);
        let body = h.world().get::<ObstacleBody>(o).map(|b| b.pose);
        if let Some(p) = body {
            assert!(p.translation.vector.iter().all(|x| x.is_finite()), "the obstacle moved to {p:?}");
        }
        assert_arm_sane(h.world(), arm, "NaN script");
        h.assert_message(Some(o), "ObstacleCollider replaced with a NaN script");
    });

    // --- The plugin: configuration edited every frame ------------------------------------------
    c("plugin_params_edited_every_frame", || {
        // Every frame: a valid change (the fault reaction), an invalid one (gravity NaN), a
        // change of the world (control period). The arm runs exactly as untouched.
        let (a, b, e) = edited_run(
            40,
            5,
            |_, _| {},
            |w, _, k| {
                let mut p = w.resource_mut::<PassiveImpedanceParams>();
                match k % 3 {
                    0 => {
                        p.fault_reaction = if k % 2 == 0 {
                            FaultReaction::Float
                        } else {
                            FaultReaction::Brake { damping: 2.0 }
                        }
                    }
                    1 => p.gravity.y = f64::NAN,
                    _ => {
                        *p = plugin_config();
                        p.control_period = 2e-3;
                    }
                }
            },
        );
        a.assert_message(None, "invalid edits every frame");
        assert_eq!(a.world().resource::<SimClock>(), b.world().resource::<SimClock>());
        assert_arm_sane(a.world(), e, "edited every frame");
        assert_same_bits(
            "the arm against the untouched run",
            &arm_bits(a.world(), e),
            &arm_bits(b.world(), e),
        );
        let accepted = a.world().resource::<AcceptedParams>().get();
        assert!(
            accepted.gravity.iter().all(|g| g.is_finite()) && accepted.control_period == 1e-3,
            "{accepted:?}"
        );
    });

    // --- The plugin: entity lifecycle edits ----------------------------------------------------
    c("plugin_despawn_in_the_spawn_frame", || {
        // An arm spawned and despawned before it was ever built, and one despawned in the frame
        // a second one is spawned: no panic, nothing left behind, the other arm untouched.
        let mut a = Harness::new(plugin_config());
        let mut b = Harness::new(plugin_config());
        let keep = a.spawn_arm(BASES[0]);
        b.spawn_arm(BASES[0]);
        a.run(3);
        b.run(3);
        let counts = a.counts();
        let gone = a.spawn_arm(BASES[1]);
        a.world_mut().entity_mut(gone).despawn();
        a.run(3);
        b.run(3);
        assert_eq!(a.counts(), counts);
        let built = a.spawn_arm(BASES[1]);
        a.run(2);
        b.run(2);
        a.world_mut().entity_mut(built).despawn();
        let fresh = a.spawn_arm(BASES[1]);
        a.run(5);
        b.run(5);
        arm_finite(a.world(), fresh, "spawned in the despawn frame");
        assert_same_bits("the arm left", &arm_bits(a.world(), keep), &arm_bits(b.world(), keep));
    });
    c("plugin_controller_params_removed_after_spawn", || {
        // Removing ArmControllerParams after spawn: no panic, the arm finite.
        let (a, _b, e) = edited_run(
            25,
            10,
            |w, e| {
                w.entity_mut(e).remove::<ArmControllerParams>();
            },
            |_, _, _| {},
        );
        assert_arm_sane(a.world(), e, "params removed");
    });
    c("plugin_params_removed_then_joint_state_replaced", || {
        // ArmControllerParams removed, then JointState replaced with one of 2 joints (the
        // plugin rebuilds a replaced runtime component): no panic.
        let (a, _b, e) = edited_run(
            25,
            10,
            |w, e| {
                w.entity_mut(e).remove::<ArmControllerParams>();
                w.entity_mut(e).insert(JointState {
                    q: DVector::zeros(2),
                    qd: DVector::zeros(2),
                });
            },
            |_, _, _| {},
        );
        arm_finite(a.world(), e, "params removed, JointState of 2");
    });
    c("plugin_arm_model_replaced_then_hand_force", || {
        // The Arm description replaced after spawn with the Panda's model (7 joints), then a
        // hand force on body 6 (valid for the Panda, not for the built 4R arm): no panic;
        // refused and reported.
        let (a, _b, e) = edited_run(
            25,
            10,
            |w, e| {
                w.entity_mut(e).insert(Arm::new(panda()));
                w.entity_mut(e).insert(HandForces(vec![passive_impedance::HandForce {
                    body: 6,
                    point: Vector3::zeros(),
                    force: Vector3::new(0.0, 1.0, 0.0),
                }]));
            },
            |_, _, _| {},
        );
        arm_finite(a.world(), e, "Arm replaced");
        a.assert_message(Some(e), "hand force on body 6 of a 4R arm");
    });
    c("plugin_arm_faulted_inserted_before_build", || {
        // ArmFaulted inserted with the description: the arm is built under its reaction; the
        // removal resumes control. No panic, finite, and the reaction keeps it bounded.
        let mut h = Harness::new(plugin_config());
        let e = h.spawn_arm(BASES[0]);
        h.world_mut().entity_mut(e).insert(ArmFaulted(ArmFault {
            t: f64::NAN,
            error: ControlError::NonFinite {
                quantity: "inserted by the app",
            },
        }));
        h.run(10);
        assert_arm_sane(h.world(), e, "faulted from the start");
        assert!(h.world().get::<ArmSample>(e).unwrap().0.fault, "the arm was not under its reaction");
        h.world_mut().entity_mut(e).remove::<ArmFaulted>();
        h.run(10);
        assert_arm_sane(h.world(), e, "resumed");
    });

    // --- The plugin: its resources -----------------------------------------------------------
    c("plugin_rapier_world_removed", || {
        // Removing the RapierWorld resource mid-run: no panic (the arms' bodies are gone with
        // it: the arms must be reported, not read from a world that does not have them).
        let mut h = Harness::new(plugin_config());
        let e = h.spawn_arm(BASES[0]);
        h.run(5);
        h.world_mut().remove_resource::<RapierWorld>();
        h.run(5);
        eprintln!("after removing RapierWorld: messages {:?}", h.msgs);
        let _ = e;
    });
    c("plugin_rapier_world_replaced", || {
        // An app inserting a fresh RapierWorld (with the right gravity and step): no panic.
        let mut h = Harness::new(plugin_config());
        let e = h.spawn_arm(BASES[0]);
        h.run(5);
        h.world_mut().insert_resource(RapierWorld(
            passive_impedance::new_rapier_world(Vector3::new(0.0, -9.81, 0.0), 1e-3, 4).unwrap(),
        ));
        h.run(5);
        eprintln!("after replacing RapierWorld: messages {:?}", h.msgs);
        let _ = e;
    });
    c("plugin_sim_clock_removed", || {
        let mut h = Harness::new(plugin_config());
        let e = h.spawn_arm(BASES[0]);
        h.run(5);
        h.world_mut().remove_resource::<SimClock>();
        h.run(5);
        eprintln!("after removing SimClock: messages {:?}", h.msgs);
        let _ = e;
    });
    c("plugin_sim_clock_ticks_max", || {
        // SimClock is a public resource with public fields: ticks = u64::MAX must not overflow.
        let mut h = Harness::new(plugin_config());
        let e = h.spawn_arm(BASES[0]);
        h.run(5);
        *h.world_mut().resource_mut::<SimClock>() = SimClock { t: 0.005, ticks: u64::MAX };
        h.run(3);
        arm_finite(h.world(), e, "ticks = u64::MAX");
    });
    c("plugin_sim_clock_t_nan_with_scripted_obstacle", || {
        // SimClock { t: NaN } for one period with a scripted obstacle in the world: no panic;
        // the clock is the plugin's count of periods, put back (reported), the obstacle stays
        // finite.
        let mut h = Harness::new(plugin_config());
        let e = h.spawn_arm(BASES[0]);
        h.world_mut()
            .spawn(ObstacleCollider(scripted_ball(&[(0.0, [3.0, 3.0, 0.0]), (10.0, [3.5, 3.0, 0.0])])));
        h.run(5);
        h.world_mut().resource_mut::<SimClock>().t = f64::NAN;
        h.run(3);
        arm_finite(h.world(), e, "t = NaN");
        h.assert_message(None, "t = NaN");
        assert!(h.world().resource::<SimClock>().t.is_finite());
    });

    v
}
