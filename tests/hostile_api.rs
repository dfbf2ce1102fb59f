//! Issue 15: the hostile-API suite. Typed hostile calls through the public Rust API (the
//! controller, the robot model, the dynamics functions, the rapier plant) and through the bevy
//! plugin, each case in its own process, so that a panic, an abort or a hang is caught and
//! reported as the case's failure instead of taking the suite down.
//!
//! `hostile_api` spawns this test binary once per case (`--exact hostile_api_child` with
//! `HOSTILE_CASE=<name>`), kills a child after 20 s, and reports
//! `hostile API: N cases, P passed, F failed` with the failures' stderr. `hostile_api_child`
//! does nothing unless `HOSTILE_CASE` is set. `HOSTILE_ONLY=<substring>` runs a subset.
//!
//! Each case checks the contract, not only the absence of a crash:
//! - a refused call returns `Err` (never panics) and leaves the object bit-identical: a valid
//!   history with the refused call in the middle equals, bit for bit (`f64::to_bits`), the same
//!   history alone;
//! - every `Ok` result is finite;
//! - nothing invalid is accepted silently;
//! - in the plugin, an invalid value is never applied: the app is told (a component and/or a
//!   `PassiveImpedanceError` message), the arms keep running exactly as without the edit, and
//!   other arms are untouched.

use bevy_app::{App, Update};
use bevy_ecs::message::Messages;
use bevy_ecs::prelude::*;
use bevy_time::{TimePlugin, TimeUpdateStrategy};
use nalgebra::{DVector, Isometry3, Matrix3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3};
use passive_impedance::prelude::*;
use passive_impedance::{AcceptedParams, ArmFault, Frame, HandForce, Inertia, Obstacle, ObstacleShape, PushProfile, ResolvedPush};
use std::io::Read;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[path = "common/api_fixtures.rs"]
mod api_fixtures;
use api_fixtures::*;

// ------------------------------------------------------------------------------------------
// The runner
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
        .args(["--exact", "hostile_api_child", "--nocapture", "--test-threads", "1"])
        .env("HOSTILE_CASE", name)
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
fn hostile_api() {
    if std::env::var_os("HOSTILE_CASE").is_some() {
        return;
    }
    let all = cases();
    let mut names: Vec<&str> = all.iter().map(|c| c.0).collect();
    names.sort();
    for w in names.windows(2) {
        assert_ne!(w[0], w[1], "duplicate case name");
    }
    let only = std::env::var("HOSTILE_ONLY").ok();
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
        "hostile API: {n} cases, {} passed, {} failed ({:.1} s)",
        n - failed.len(),
        failed.len(),
        started.elapsed().as_secs_f64()
    );
    for o in &failed {
        println!("FAILED {} ({}, {:.1} s)\n{}", o.name, o.status, o.seconds, tail(&o.stderr));
    }
    assert_eq!(failed.len(), 0, "{} of {n} hostile-API cases failed (listed above)", failed.len());
}

#[test]
fn hostile_api_child() {
    let Ok(name) = std::env::var("HOSTILE_CASE") else { return };
    let all = cases();
    let case = all
        .iter()
        .find(|c| c.0 == name)
        .unwrap_or_else(|| panic!("unknown hostile case {name}"));
    (case.1)();
}

// ------------------------------------------------------------------------------------------
// Shared fixtures and checks
// ------------------------------------------------------------------------------------------

const DT: f64 = 1e-3;

/// The time and the benign sample at the middle of the history, where hostile calls go.
fn mid() -> (f64, Vec<f64>, Vec<f64>) {
    let t = 10.0 * DT;
    let (q, qd) = benign(t);
    (t, q, qd)
}

/// What a caller can see of a controller: its last record, its state, its torque.
fn snapshot(c: &Controller) -> Vec<f64> {
    let mut v = Vec::new();
    push_diag(c.diagnostics(), &mut v);
    push_state(c.state(), &mut v);
    push_v(&mut v, c.torque());
    v
}

/// A call's result without what it borrows.
fn r<T, E: std::fmt::Display>(x: Result<T, E>) -> Result<(), String> {
    x.map(|_| ()).map_err(|e| e.to_string())
}

/// The contract of a refused call: `Err`, the controller unchanged, and the history with the
/// call in its middle equal bit for bit to the history alone.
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

/// Controller::new with the benign parameters changed by `f` must refuse them.
fn new_refused(what: &str, f: impl FnOnce(&mut ControllerParams)) {
    let mut p = params4();
    f(&mut p);
    match Controller::new(model4(), p, &q0()) {
        Ok(_) => panic!("{what}: Controller::new accepted the parameters"),
        Err(e) => eprintln!("{what}: refused: {e}"),
    }
}

fn new_refused_q0(what: &str, q: Vec<f64>) {
    match Controller::new(model4(), params4(), &q) {
        Ok(_) => panic!("{what}: Controller::new accepted q0 = {q:?}"),
        Err(e) => eprintln!("{what}: refused: {e}"),
    }
}

/// A gain of `gain` 1/s set by `f`: the benign history (dt = 1 ms, gain·dt = 0.5) runs; a
/// step of 10 ms (gain·dt = 5 > MAX_GAIN_TIMES_DT) must be refused.
fn gain_dt_refused(what: &str, f: fn(&mut ControllerParams)) {
    let build = || {
        controller_with(|p| {
            p.primary.target_gain = 0.5;
            p.null_space.target_gain = 0.5;
            p.null_space.drift_gain = 0.5;
            f(p);
        })
    };
    let (t, q, qd) = mid();
    refused_unchanged(what, build, |c| r(c.step(t, &q, &qd, 0.01)));
}

fn step_refused(what: &str, t: f64, q: Vec<f64>, qd: Vec<f64>, dt: f64) {
    refused_unchanged(what, controller, |c| r(c.step(t, &q, &qd, dt)));
}

fn evaluate_refused(what: &str, t: f64, q: Vec<f64>, qd: Vec<f64>, state: impl FnOnce(&mut ControllerState), scales: FlowScales) {
    refused_unchanged(what, controller, |c| {
        let mut s = c.state().clone();
        state(&mut s);
        r(c.evaluate(t, &q, &qd, &s, scales))
    });
}

fn set_state_refused(what: &str, f: impl FnOnce(&mut ControllerState)) {
    refused_unchanged(what, controller, |c| {
        let mut s = c.state().clone();
        f(&mut s);
        r(c.set_state(&s))
    });
}

fn set_stiffness_refused(what: &str, build: fn() -> Controller, command: StiffnessCommand) {
    refused_unchanged(what, build, |c| {
        let level = if matches!(command, StiffnessCommand::Joint(_)) {
            c.level_count()
        } else {
            1
        };
        r(c.set_stiffness(level, command))
    });
}

fn set_params_refused(what: &str, f: impl FnOnce(&mut ControllerParams)) {
    refused_unchanged(what, controller, |c| {
        let mut p = c.params().clone();
        f(&mut p);
        r(c.set_params(p))
    });
}

fn pose_command(position: Vector3<f64>, orientation: UnitQuaternion<f64>) -> PoseCommand {
    PoseCommand {
        position,
        velocity: Vector3::zeros(),
        orientation,
        angular_velocity: Vector3::zeros(),
    }
}

fn zero_quaternion() -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, 0.0, 0.0, 0.0))
}

fn primary_target_refused(what: &str, command: PoseCommand) {
    refused_unchanged(what, controller, |c| r(c.set_primary_target(command)));
}

/// What a call returned: `None` for a call that cannot report an error (returns `()`).
trait CallResult {
    fn result(self) -> Option<Result<(), String>>;
}
impl CallResult for () {
    fn result(self) -> Option<Result<(), String>> {
        None
    }
}
impl<T, E: std::fmt::Debug> CallResult for Result<T, E> {
    fn result(self) -> Option<Result<(), String>> {
        Some(self.map(|_| ()).map_err(|e| format!("{e:?}")))
    }
}

/// A model from a builder that returns it or a `Result` of it.
trait ModelResult {
    fn model(self) -> Result<RobotModel, String>;
}
impl ModelResult for RobotModel {
    fn model(self) -> Result<RobotModel, String> {
        Ok(self)
    }
}
impl<E: std::fmt::Debug> ModelResult for Result<RobotModel, E> {
    fn model(self) -> Result<RobotModel, String> {
        self.map_err(|e| format!("{e:?}"))
    }
}

/// plant_acceleration with a hostile `tau_ext` or output: an `Err` (or a signature that makes the
/// call impossible), never a panic, never a silent acceptance.
fn plant_acceleration_refused(what: &str, tau_ext: Option<Vec<f64>>, out_len: usize) {
    let mut c = controller();
    let mut h = Vec::new();
    history(&mut c, 0..5, &mut h);
    let before = snapshot(&c);
    let mut qdd = DVector::from_element(out_len, 0.0);
    let result = c.plant_acceleration(tau_ext.as_deref(), &mut qdd).result();
    assert_same_bits(&format!("{what}: the controller after plant_acceleration"), &snapshot(&c), &before);
    match result {
        Some(Err(e)) => eprintln!("{what}: refused: {e}"),
        Some(Ok(())) => panic!("{what}: accepted (qdd = {:?})", qdd.as_slice()),
        None => panic!(
            "{what}: plant_acceleration returned () (it cannot refuse the call): the invalid call was accepted silently, qdd = {:?}",
            qdd.as_slice()
        ),
    }
}

/// The parts of the planar nR arm (the built-in 4R's for n = 4, with the URDF's ±6.2832 rad).
#[allow(clippy::approx_constant)]
fn planar_parts(n: usize) -> (Vec<Joint>, Vec<Inertia>, Vec<Frame>) {
    let link = 0.5;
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
        bodies.push(Inertia::point_mass(0.5, Vector3::new(link / 2.0, 0.0, 0.0)));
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

struct Parts {
    joints: Vec<Joint>,
    bodies: Vec<Inertia>,
    frames: Vec<Frame>,
    gravity: Vector3<f64>,
}

fn model_refused(what: &str, f: impl FnOnce(&mut Parts)) {
    let (joints, bodies, frames) = planar_parts(4);
    let mut p = Parts {
        joints,
        bodies,
        frames,
        gravity: Vector3::new(0.0, -9.81, 0.0),
    };
    f(&mut p);
    match RobotModel::new("hostile", p.joints, p.bodies, p.frames, "ee", p.gravity) {
        Ok(m) => panic!(
            "{what}: RobotModel::new accepted it (joint 1: axis {:?}, origin rotation {:?}, limits {:?}; tip placement {:?})",
            m.joints()[0].axis.as_ref(),
            m.joints()[0].origin.rotation.coords.as_slice(),
            m.joints()[0].limits,
            m.tip().placement.translation.vector.as_slice()
        ),
        Err(e) => eprintln!("{what}: refused: {e}"),
    }
}

fn planar_model(n: usize) -> RobotModel {
    let (j, b, f) = planar_parts(n);
    RobotModel::new("planar", j, b, f, "ee", Vector3::new(0.0, -9.81, 0.0)).expect("the planar arm is valid")
}

/// A dynamics function's refusal: `Err`, and `data` untouched.
fn dynamics_refused(what: &str, data: Data, call: impl FnOnce(&RobotModel, &mut Data) -> Result<(), String>) {
    let model = RobotModel::planar_4r();
    let mut data = data;
    let before = format!("{data:?}");
    match call(&model, &mut data) {
        Ok(()) => panic!("{what}: accepted"),
        Err(e) => eprintln!("{what}: refused: {e}"),
    }
    assert_eq!(format!("{data:?}"), before, "{what}: the refused call changed the workspace");
}

// ------------------------------------------------------------------------------------------
// The rapier plant
// ------------------------------------------------------------------------------------------

fn sim() -> RapierSim {
    RapierSim::new(Vector3::new(0.0, -9.81, 0.0), Timing { dt: DT, substeps: 1 }, 4).unwrap()
}

fn good_push() -> ResolvedPush {
    ResolvedPush {
        body: 2,
        point: Vector3::new(0.25, 0.0, 0.0),
        direction: Vector3::new(0.0, -1.0, 0.0),
        peak: 10.0,
        onset: 0.0,
        duration: 1.0,
        profile: PushProfile::MinimumJerk,
    }
}

fn sim_bits(s: &RapierSim, arm: usize) -> Vec<f64> {
    let a = &s.arms()[arm];
    let mut v = Vec::new();
    push_v(&mut v, &a.sample().q);
    push_v(&mut v, &a.sample().qd);
    push_v(&mut v, a.torque());
    push_diag(&a.sample().control, &mut v);
    v
}

fn sim_counts(s: &RapierSim) -> (usize, usize) {
    (s.world().bodies.len(), s.world().colliders.len())
}

/// add_arm with a hostile spec next to a valid arm: `Err`, nothing built, and the valid arm
/// runs exactly as alone.
fn add_arm_refused(what: &str, f: impl FnOnce(&mut ArmSpec)) {
    let mut s = sim();
    s.add_arm(arm_spec([0.0; 3])).expect("the valid arm");
    let counts = sim_counts(&s);
    let mut bad = arm_spec([0.0, 0.0, 1.0]);
    f(&mut bad);
    match s.add_arm(bad) {
        Ok(i) => panic!("{what}: add_arm accepted it (arm {i})"),
        Err(e) => eprintln!("{what}: refused: {e}"),
    }
    assert_eq!(s.arms().len(), 1, "{what}: an arm was added");
    assert_eq!(sim_counts(&s), counts, "{what}: (bodies, colliders) of the world changed");
    let mut alone = sim();
    alone.add_arm(arm_spec([0.0; 3])).unwrap();
    for k in 0..20 {
        s.step();
        alone.step();
        assert_same_bits(
            &format!("{what}: the valid arm at period {k}"),
            &sim_bits(&s, 0),
            &sim_bits(&alone, 0),
        );
    }
    assert_finite(what, &sim_bits(&s, 0));
}

/// A hostile value written into an arm's public field between periods: no panic, the arm
/// stays finite and bounded, and the value is not applied (the arm runs as without it).
fn sim_field_not_applied(what: &str, f: impl FnOnce(&mut RapierSim)) {
    let mut s = sim();
    s.add_arm(arm_spec([0.0; 3])).unwrap();
    let mut alone = sim();
    alone.add_arm(arm_spec([0.0; 3])).unwrap();
    for _ in 0..5 {
        s.step();
        alone.step();
    }
    f(&mut s);
    for _ in 0..20 {
        s.step();
        alone.step();
    }
    assert_finite(&format!("{what}: the arm"), &sim_bits(&s, 0));
    assert_same_bits(
        &format!("{what}: the arm against the same arm without the value"),
        &sim_bits(&s, 0),
        &sim_bits(&alone, 0),
    );
}

fn add_obstacle_refused(what: &str, o: Obstacle) {
    let mut s = sim();
    s.add_arm(arm_spec([0.0; 3])).unwrap();
    let counts = sim_counts(&s);
    match s.add_obstacle(o) {
        Ok(i) => panic!("{what}: add_obstacle accepted it (obstacle {i})"),
        Err(e) => eprintln!("{what}: refused: {e}"),
    }
    assert!(s.obstacles().is_empty(), "{what}: an obstacle was added");
    assert_eq!(sim_counts(&s), counts, "{what}: (bodies, colliders) of the world changed");
    for _ in 0..10 {
        s.step();
    }
    assert_finite(what, &sim_bits(&s, 0));
}

// ------------------------------------------------------------------------------------------
// The plugin
// ------------------------------------------------------------------------------------------

/// An app with the plugin and every message it sent.
struct Harness {
    app: App,
    msgs: Vec<PassiveImpedanceError>,
}

impl Harness {
    /// One control period per `update` (the plugin in `Update`).
    fn new(config: PassiveImpedanceParams) -> Self {
        let mut app = App::new();
        app.insert_resource(config);
        app.add_plugins(PassiveImpedancePlugin::default().in_schedule(Update));
        Self::finish(app)
    }

    /// The plugin in `FixedUpdate` at the control period, the clock 5 ms per frame.
    fn fixed(config: PassiveImpedanceParams) -> Self {
        let mut app = App::new();
        app.insert_resource(config);
        app.add_plugins((TimePlugin, PassiveImpedancePlugin::default()))
            .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(5)));
        Self::finish(app)
    }

    fn finish(mut app: App) -> Self {
        app.add_message::<PassiveImpedanceError>();
        app.finish();
        app.cleanup();
        Self { app, msgs: Vec::new() }
    }

    fn run(&mut self, n: usize) {
        for _ in 0..n {
            self.app.update();
            if let Some(mut m) = self.app.world_mut().get_resource_mut::<Messages<PassiveImpedanceError>>() {
                self.msgs.extend(m.drain());
            }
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

/// Everything an app sees of an arm's period.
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

fn clock_bits(w: &World) -> Vec<f64> {
    let c = w.resource::<SimClock>();
    vec![c.t, c.ticks as f64]
}

/// The arm is finite, its record too, and its kinetic energy is bounded.
fn assert_arm_sane(w: &World, e: Entity, what: &str) {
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
    if s.q.len() == model.nq() && s.qd.len() == model.nq() {
        let mut data = Data::new(&model);
        let ke = passive_impedance::dynamics::kinetic_energy(&model, &mut data, s.q.as_slice(), s.qd.as_slice()).unwrap();
        assert!(ke < 50.0, "{what}: the arm's kinetic energy is {ke} J");
    }
}

fn force_fault(w: &mut World, e: Entity) {
    let t = w.resource::<SimClock>().t;
    w.entity_mut(e).insert(ArmFaulted(ArmFault {
        t,
        error: ControlError::NonFinite {
            quantity: "fault forced by the test",
        },
    }));
}

/// Two arms; `at_spawn` edits the first one's entity before the first period, `later` after 10
/// periods; with `fault`, both harnesses' first arm is put under its fault reaction after 15
/// periods. Returns the edited harness and the reference (no edits), and the arms.
fn two_arm_runs(at_spawn: impl Fn(&mut World, Entity), later: impl Fn(&mut World, Entity), fault: bool) -> (Harness, Harness, [Entity; 2]) {
    let mut a = Harness::new(plugin_config());
    let mut b = Harness::new(plugin_config());
    let arms = [a.spawn_arm(BASES[0]), a.spawn_arm(BASES[1])];
    let arms_b = [b.spawn_arm(BASES[0]), b.spawn_arm(BASES[1])];
    assert_eq!(arms, arms_b);
    at_spawn(a.world_mut(), arms[0]);
    a.run(10);
    b.run(10);
    later(a.world_mut(), arms[0]);
    a.run(5);
    b.run(5);
    if fault {
        force_fault(a.world_mut(), arms[0]);
        force_fault(b.world_mut(), arms[0]);
    }
    a.run(10);
    b.run(10);
    (a, b, arms)
}

/// The contract of a refused value on the first arm: reported for that arm, never applied
/// (both arms run bit for bit as without it), the arms finite.
fn plugin_refused(what: &str, at_spawn: impl Fn(&mut World, Entity), later: impl Fn(&mut World, Entity), fault: bool) {
    plugin_refused_with(what, at_spawn, later, fault, false)
}

/// With `must_run`, the arm must also not be faulted by the refused value: it keeps running.
fn plugin_refused_with(what: &str, at_spawn: impl Fn(&mut World, Entity), later: impl Fn(&mut World, Entity), fault: bool, must_run: bool) {
    let (a, b, arms) = two_arm_runs(at_spawn, later, fault);
    if a.world().get::<ArmSpawnFailed>(arms[0]).is_some() {
        // Refused at spawn: the arm is not built at all, which never applies the value either.
        a.assert_message(Some(arms[0]), what);
        assert!(
            a.world().get::<RapierMultibody>(arms[0]).is_none(),
            "{what}: the arm failed to spawn but was built"
        );
        assert_arm_sane(a.world(), arms[1], &format!("{what}: the other arm"));
        assert_same_bits(
            &format!("{what}: the other arm against the run without the value"),
            &arm_bits(a.world(), arms[1]),
            &arm_bits(b.world(), arms[1]),
        );
        return;
    }
    if must_run && let Some(f) = a.world().get::<ArmFaulted>(arms[0]) {
        panic!("{what}: the arm was faulted ({}) instead of refusing the value and running on", f.0);
    }
    for (k, &e) in arms.iter().enumerate() {
        assert_arm_sane(a.world(), e, &format!("{what}: arm {k}"));
    }
    a.assert_message(Some(arms[0]), what);
    assert_same_bits(
        &format!("{what}: the other arm against the run without the value"),
        &arm_bits(a.world(), arms[1]),
        &arm_bits(b.world(), arms[1]),
    );
    assert_same_bits(
        &format!("{what}: the arm against the run without the value (it was applied)"),
        &arm_bits(a.world(), arms[0]),
        &arm_bits(b.world(), arms[0]),
    );
}

fn nothing(_: &mut World, _: Entity) {}

fn reaction_at_spawn(reaction: FaultReaction) -> impl Fn(&mut World, Entity) {
    move |w, e| {
        w.entity_mut(e).insert(ArmFaultReaction(reaction));
    }
}

fn pushes_on(pushes: Vec<ResolvedPush>) -> impl Fn(&mut World, Entity) {
    move |w, e| {
        w.entity_mut(e).insert(Pushes(pushes.clone()));
    }
}

fn hands_on(hands: Vec<HandForce>) -> impl Fn(&mut World, Entity) {
    move |w, e| {
        w.entity_mut(e).insert(HandForces(hands.clone()));
    }
}

fn target_on(cmd: TargetCommand) -> impl Fn(&mut World, Entity) {
    move |w, e| {
        w.entity_mut(e).insert(cmd.clone());
    }
}

fn arm_params_on(f: fn(&mut ControllerParams)) -> impl Fn(&mut World, Entity) {
    move |w, e| {
        let mut p = params4();
        f(&mut p);
        w.entity_mut(e).insert(ArmControllerParams(p));
    }
}

/// A target command (or parameters) refused: also, the arm is not faulted — it keeps running.
fn plugin_refused_running(what: &str, later: impl Fn(&mut World, Entity)) {
    plugin_refused_with(what, nothing, later, false, true)
}

/// A configuration that is invalid from the start: no panic, reported with `entity: None`, and
/// never applied.
fn config_refused_at_start(what: &str, fixed: bool, f: fn(&mut PassiveImpedanceParams)) {
    let mut config = plugin_config();
    f(&mut config);
    let mut h = if fixed {
        Harness::fixed(config.clone())
    } else {
        Harness::new(config.clone())
    };
    let arm = h.spawn_arm(BASES[0]);
    h.run(20);
    h.assert_message(None, what);
    if let Some(accepted) = h.world().get_resource::<AcceptedParams>() {
        assert_ne!(accepted.get(), config, "{what}: the invalid configuration was accepted");
    }
    if let Some(rw) = h.world().get_resource::<RapierWorld>() {
        let g = rw.0.gravity;
        let dt = rw.0.integration_parameters.dt;
        assert!(g.is_finite(), "{what}: the rapier world's gravity is {g:?}");
        assert!(dt.is_finite() && dt > 0.0 && dt <= 1.0, "{what}: the rapier world's step is {dt}");
    }
    let t = h.world().resource::<SimClock>().t;
    assert!(t.is_finite(), "{what}: the clock is at {t}");
    if h.world().get::<RapierMultibody>(arm).is_some() {
        assert_arm_sane(h.world(), arm, what);
    }
}

/// The same edit made while the world runs: refused with a message, the run unchanged.
fn config_refused_later(what: &str, f: fn(&mut PassiveImpedanceParams)) {
    let mut a = Harness::new(plugin_config());
    let mut b = Harness::new(plugin_config());
    let arms = [a.spawn_arm(BASES[0]), a.spawn_arm(BASES[1])];
    b.spawn_arm(BASES[0]);
    b.spawn_arm(BASES[1]);
    a.run(10);
    b.run(10);
    f(&mut a.world_mut().resource_mut::<PassiveImpedanceParams>());
    a.run(10);
    b.run(10);
    a.assert_message(None, what);
    assert_same_bits(&format!("{what}: the clock"), &clock_bits(a.world()), &clock_bits(b.world()));
    for (k, &e) in arms.iter().enumerate() {
        assert_arm_sane(a.world(), e, &format!("{what}: arm {k}"));
        assert_same_bits(
            &format!("{what}: arm {k} against the run without the edit"),
            &arm_bits(a.world(), e),
            &arm_bits(b.world(), e),
        );
    }
}

/// An obstacle refused at spawn: `ObstacleFailed`, a message, nothing built, the arm untouched.
fn obstacle_refused(what: &str, collider: Obstacle, pose: Option<Isometry3<f64>>) {
    let mut a = Harness::new(plugin_config());
    let mut b = Harness::new(plugin_config());
    let arm = a.spawn_arm(BASES[0]);
    b.spawn_arm(BASES[0]);
    a.run(3);
    b.run(3);
    let counts = a.counts();
    let mut e = a.world_mut().spawn(ObstacleCollider(collider));
    if let Some(p) = pose {
        e.insert(ObstaclePose(p));
    }
    let o = e.id();
    a.run(10);
    b.run(10);
    assert!(a.world().get::<ObstacleBody>(o).is_none(), "{what}: the obstacle was built");
    assert_eq!(a.counts(), counts, "{what}: (bodies, colliders) of the rapier world changed");
    assert!(
        a.world().get::<ObstacleFailed>(o).is_some(),
        "{what}: the obstacle has no ObstacleFailed"
    );
    a.assert_message(Some(o), what);
    assert_arm_sane(a.world(), arm, what);
    assert_same_bits(&format!("{what}: the arm"), &arm_bits(a.world(), arm), &arm_bits(b.world(), arm));
}

/// A kinematic obstacle's pose refused after spawn: reported, the obstacle stays where it was.
fn obstacle_pose_refused(what: &str, pose: Isometry3<f64>) {
    let mut h = Harness::new(plugin_config());
    let arm = h.spawn_arm(BASES[0]);
    let start = Isometry3::translation(3.0, 3.0, 0.0);
    let o = h
        .world_mut()
        .spawn((ObstacleCollider(ball(0.05, [0.0; 3])), ObstaclePose(start)))
        .id();
    h.run(5);
    let body = *h.world().get::<ObstacleBody>(o).expect("the valid obstacle is built");
    let rb = body.handle.body.expect("a kinematic obstacle has a body");
    let position = |h: &Harness| {
        format!(
            "{:?}",
            h.world()
                .resource::<RapierWorld>()
                .0
                .bodies
                .get(rb)
                .map(|b| format!("{:?}", b.position()))
        )
    };
    let before = position(&h);
    h.world_mut().get_mut::<ObstaclePose>(o).unwrap().0 = pose;
    h.run(5);
    h.assert_message(Some(o), what);
    let now = *h.world().get::<ObstacleBody>(o).expect("the obstacle is still built");
    assert_eq!(now.pose, body.pose, "{what}: the obstacle's pose was changed");
    assert_eq!(position(&h), before, "{what}: the obstacle's rapier body moved");
    assert_arm_sane(h.world(), arm, what);
}

/// An obstacle despawned mid-run: no panic, the rapier world back to what it was.
fn obstacle_despawned(what: &str, pose: Option<Isometry3<f64>>) {
    let mut h = Harness::new(plugin_config());
    let arm = h.spawn_arm(BASES[0]);
    h.run(3);
    let counts = h.counts();
    let mut e = h.world_mut().spawn(ObstacleCollider(ball(0.1, [3.0, 3.0, 0.0])));
    if let Some(p) = pose {
        e.insert(ObstaclePose(p));
    }
    let o = e.id();
    h.run(5);
    assert!(h.world().get::<ObstacleBody>(o).is_some(), "{what}: the obstacle was not built");
    assert_ne!(h.counts(), counts, "{what}: the obstacle added nothing to the world");
    h.world_mut().entity_mut(o).despawn();
    h.run(5);
    assert_eq!(h.counts(), counts, "{what}: (bodies, colliders) after the despawn");
    assert_arm_sane(h.world(), arm, what);
}

/// An arm that cannot be built: `ArmSpawnFailed`, a message, nothing built, the other arm
/// untouched.
fn arm_spawn_refused(what: &str, f: impl Fn(&mut EntityWorldMut)) {
    let mut a = Harness::new(plugin_config());
    let mut b = Harness::new(plugin_config());
    let good = a.spawn_arm(BASES[0]);
    b.spawn_arm(BASES[0]);
    a.run(3);
    b.run(3);
    let counts = a.counts();
    let mut e = a.world_mut().spawn(arm_bundle(BASES[1]));
    f(&mut e);
    let bad = e.id();
    a.run(10);
    b.run(10);
    assert!(
        a.world().get::<ArmSpawnFailed>(bad).is_some(),
        "{what}: the arm has no ArmSpawnFailed"
    );
    assert!(a.world().get::<RapierMultibody>(bad).is_none(), "{what}: the arm was built");
    assert_eq!(a.counts(), counts, "{what}: (bodies, colliders) of the rapier world changed");
    a.assert_message(Some(bad), what);
    assert_same_bits(
        &format!("{what}: the other arm"),
        &arm_bits(a.world(), good),
        &arm_bits(b.world(), good),
    );
}

/// JointState replaced by the app with vectors of the wrong length: no panic, the other arm
/// untouched, everything finite.
fn joint_state_replaced(what: &str, n: usize) {
    let (a, b, arms) = two_arm_runs(
        nothing,
        move |w, e| {
            w.entity_mut(e).insert(JointState {
                q: DVector::from_element(n, 0.1),
                qd: DVector::zeros(n),
            });
        },
        false,
    );
    assert_arm_sane(a.world(), arms[0], what);
    assert_same_bits(
        &format!("{what}: the other arm"),
        &arm_bits(a.world(), arms[1]),
        &arm_bits(b.world(), arms[1]),
    );
}

/// A runtime component replaced by the app with one of another arm's size: no panic, the arm
/// finite, the other arm untouched.
fn runtime_replaced(what: &'static str, replace: fn(&mut World, Entity)) {
    let (a, b, arms) = two_arm_runs(nothing, replace, false);
    assert_arm_sane(a.world(), arms[0], what);
    assert_same_bits(
        &format!("{what}: the other arm"),
        &arm_bits(a.world(), arms[1]),
        &arm_bits(b.world(), arms[1]),
    );
}

// ------------------------------------------------------------------------------------------
// The cases
// ------------------------------------------------------------------------------------------

fn cases() -> Vec<(&'static str, fn())> {
    let mut v: Vec<(&'static str, fn())> = Vec::new();
    let mut c = |name: &'static str, f: fn()| v.push((name, f));

    // --- Controller::new with bad parameters ---------------------------------------------
    c("new_primary_stiffness_nan", || {
        new_refused("K1 NaN", |p| p.primary.stiffness.constant = Gain::Isotropic(f64::NAN))
    });
    c("new_primary_stiffness_inf", || {
        new_refused("K1 inf", |p| p.primary.stiffness.constant = Gain::Isotropic(f64::INFINITY))
    });
    c("new_primary_stiffness_negative", || {
        new_refused("K1 < 0", |p| p.primary.stiffness.constant = Gain::Isotropic(-100.0))
    });
    c("new_primary_stiffness_1e300", || {
        new_refused("K1 1e300", |p| p.primary.stiffness.constant = Gain::Isotropic(1e300))
    });
    c("new_null_stiffness_nan", || {
        new_refused("K2 NaN", |p| {
            p.null_space.stiffness.constant = Gain::Diagonal(vec![20.0, f64::NAN, 20.0, 20.0])
        })
    });
    c("new_null_stiffness_negative", || {
        new_refused("K2 < 0", |p| p.null_space.stiffness.constant = Gain::Isotropic(-1.0))
    });
    c("new_primary_damping_nan", || {
        new_refused("D1 NaN", |p| p.primary.damping = Gain::Isotropic(f64::NAN))
    });
    c("new_primary_damping_negative", || {
        new_refused("D1 < 0", |p| p.primary.damping = Gain::Isotropic(-5.0))
    });
    c("new_null_damping_1e300", || {
        new_refused("D2 1e300", |p| p.null_space.damping = Gain::Isotropic(1e300))
    });
    c("new_null_damping_asymmetric", || {
        new_refused("D2 asymmetric", |p| {
            let mut m: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| if i == j { 1.0 } else { 0.0 }).collect()).collect();
            m[0][1] = 0.5;
            p.null_space.damping = Gain::Matrix(m);
        })
    });
    c("new_kc_plus_profile_above_max_gain", || {
        new_refused("K_c 9e8 + sinusoid 5e8 > 1e9", |p| {
            p.primary.stiffness = Stiffness::varying(
                9e8,
                Profile::Sinusoid {
                    amplitude: 5e8,
                    omega: 5.0,
                    phase: 0.0,
                },
            )
        })
    });
    c("new_profile_times_weights_above_max_gain", || {
        new_refused("K_c + 1e8 × weights 100 > 1e9", |p| {
            p.null_space.stiffness = Stiffness {
                constant: Gain::Isotropic(20.0),
                variable: Profile::Sinusoid {
                    amplitude: 1e8,
                    omega: 3.0,
                    phase: 0.0,
                },
                weights: Some(vec![100.0; 4]),
            }
        })
    });
    c("new_profile_phase_1e7", || {
        new_refused("profile phase 1e7 rad", |p| {
            p.primary.stiffness.variable = Profile::Sinusoid {
                amplitude: 30.0,
                omega: 5.0,
                phase: 1e7,
            }
        })
    });
    c("new_profile_omega_nan", || {
        new_refused("profile omega NaN", |p| {
            p.null_space.stiffness.variable = Profile::Sinusoid {
                amplitude: 8.0,
                omega: f64::NAN,
                phase: 0.0,
            }
        })
    });
    c("new_weights_wrong_length", || {
        new_refused("weights of 3 for 4 joints", |p| p.null_space.stiffness.weights = Some(vec![1.0; 3]))
    });
    c("new_singularity_max_damping_1e300", || {
        new_refused("max_damping 1e300", |p| p.singularity.max_damping = 1e300)
    });
    c("new_singularity_max_damping_nan", || {
        new_refused("max_damping NaN", |p| p.singularity.max_damping = f64::NAN)
    });
    c("new_singularity_max_damping_negative", || {
        new_refused("max_damping < 0", |p| p.singularity.max_damping = -0.01)
    });
    c("new_singularity_threshold_nan", || {
        new_refused("threshold NaN", |p| p.singularity.threshold = f64::NAN)
    });
    c("new_drift_gain_nan", || {
        new_refused("drift_gain NaN", |p| p.null_space.drift_gain = f64::NAN)
    });
    c("new_drift_gain_negative", || {
        new_refused("drift_gain < 0", |p| p.null_space.drift_gain = -5.0)
    });
    c("new_drift_gain_1e7", || {
        new_refused("drift_gain 1e7 > MAX_RATE", |p| p.null_space.drift_gain = 1e7)
    });
    c("new_primary_target_gain_nan", || {
        new_refused("target_gain NaN", |p| p.primary.target_gain = f64::NAN)
    });
    c("new_null_target_gain_negative", || {
        new_refused("null target_gain < 0", |p| p.null_space.target_gain = -1.0)
    });
    c("new_observer_gain_nan", || {
        new_refused("observer_gain NaN", |p| p.observer_gain = Some(f64::NAN))
    });
    c("new_observer_gain_zero", || {
        new_refused("observer_gain 0", |p| p.observer_gain = Some(0.0))
    });
    c("new_collision_without_observer", || {
        new_refused("collision without observer", |p| {
            p.collision = Some(CollisionDetection {
                threshold: 5.0,
                reaction: None,
            })
        })
    });
    c("new_primary_target_too_long", || {
        new_refused("3 target values for X, Y", |p| p.primary.target = vec![0.6, 0.7, 0.0])
    });
    c("new_null_target_too_short", || {
        new_refused("3 null targets for 4 joints", |p| p.null_space.target = vec![0.0; 3])
    });
    c("new_primary_target_nan", || {
        new_refused("target NaN", |p| p.primary.target = vec![f64::NAN, 0.7])
    });
    c("new_null_target_1e300", || {
        new_refused("null target 1e300", |p| p.null_space.target[2] = 1e300)
    });
    c("new_duplicated_coordinates", || {
        new_refused("X, X", |p| {
            p.primary.coordinates = vec![Coordinate::X, Coordinate::X];
        })
    });
    c("new_no_coordinates", || {
        new_refused("no coordinate", |p| {
            p.primary.coordinates = vec![];
            p.primary.target = vec![];
        })
    });
    c("new_unreachable_coordinate", || {
        new_refused("Z on a planar arm", |p| {
            p.primary.coordinates = vec![Coordinate::X, Coordinate::Z];
        })
    });
    c("new_rotation_without_orientation", || {
        new_refused("RZ without orientation", |p| {
            with_rotation(p);
            p.primary.orientation = None;
        })
    });
    c("new_rotation_without_stiffness", || {
        new_refused("RZ without rotational stiffness", |p| {
            with_rotation(p);
            p.primary.rotational_stiffness = None;
        })
    });
    c("new_orientation_without_rotation", || {
        new_refused("orientation on a position task", |p| p.primary.orientation = Some([0.0; 3]))
    });
    c("new_orientation_nan", || {
        new_refused("orientation NaN", |p| {
            with_rotation(p);
            p.primary.orientation = Some([0.0, 0.0, f64::NAN]);
        })
    });
    c("new_rotational_stiffness_indefinite", || {
        new_refused("K_o with a negative eigenvalue", |p| {
            with_rotation(p);
            p.primary.rotational_stiffness = Some(Stiffness {
                constant: Gain::Matrix(vec![vec![1.0, 2.0, 0.0], vec![2.0, 1.0, 0.0], vec![0.0, 0.0, 1.0]]),
                variable: Profile::Zero,
                weights: None,
            });
        })
    });
    c("new_tank_initial_below_s_min", || {
        new_refused("tank initial < s_min", |p| p.tank.initial = 0.01)
    });
    c("new_tank_s_min_zero", || new_refused("tank s_min 0", |p| p.tank.s_min = 0.0));
    c("new_tank_nan", || new_refused("tank s_max NaN", |p| p.tank.s_max = f64::NAN));
    c("new_tank_kappa_2", || new_refused("kappa 2", |p| p.tank.kappa = [2.0, 0.8]));
    c("new_effort_limit_negative", || {
        new_refused("effort limit < 0", |p| p.limits.effort = Some(EffortLimits::Uniform(-1.0)))
    });
    c("new_q0_nan", || new_refused_q0("q0 NaN", vec![f64::NAN, 0.0, 0.0, 0.0]));
    c("new_q0_short", || new_refused_q0("q0 of 3", vec![0.0; 3]));
    c("new_q0_beyond_limits", || new_refused_q0("q0 100 rad", vec![100.0, 0.0, 0.0, 0.0]));

    // --- gain × dt: a step too long for the gains ------------------------------------------
    c("step_drift_gain_times_dt", || {
        gain_dt_refused("drift_gain 500 × dt 0.01", |p| p.null_space.drift_gain = 500.0)
    });
    c("step_primary_target_gain_times_dt", || {
        gain_dt_refused("primary target_gain 500 × dt 0.01", |p| p.primary.target_gain = 500.0)
    });
    c("step_null_target_gain_times_dt", || {
        gain_dt_refused("null target_gain 500 × dt 0.01", |p| p.null_space.target_gain = 500.0)
    });
    c("step_observer_gain_times_dt", || {
        gain_dt_refused("observer_gain 500 × dt 0.01", |p| p.observer_gain = Some(500.0))
    });
    c("step_default_gains_with_dt_0_5", || {
        // The defaults (drift and target gains 5/s) with a step of 0.5 s: 2.5 > 1.
        let (t, q, qd) = mid();
        refused_unchanged("gains 5/s × dt 0.5", controller, |c| r(c.step(t, &q, &qd, 0.5)));
    });
    c("step_gain_times_dt_at_bound_accepted", || {
        let mut ctl = controller_with(|p| {
            p.null_space.drift_gain = 500.0;
            p.primary.target_gain = 500.0;
            p.null_space.target_gain = 500.0;
        });
        let mut h = Vec::new();
        history(&mut ctl, 0..5, &mut h);
        let (t, q, qd) = mid();
        let mut v = Vec::new();
        push_diag(ctl.step(t, &q, &qd, 2e-3).expect("gain·dt = 1 is within the bound"), &mut v);
        assert_finite("gain·dt = 1", &v);
    });

    // --- streamed targets ----------------------------------------------------------------
    c("primary_target_zero_quaternion", || {
        primary_target_refused("zero quaternion", pose_command(Vector3::new(0.6, 0.7, 0.0), zero_quaternion()))
    });
    c("primary_target_nonunit_quaternion", || {
        primary_target_refused(
            "quaternion of norm 2",
            pose_command(
                Vector3::new(0.6, 0.7, 0.0),
                UnitQuaternion::new_unchecked(Quaternion::new(2.0, 0.0, 0.0, 0.0)),
            ),
        )
    });
    c("primary_target_nan_quaternion", || {
        primary_target_refused(
            "NaN quaternion",
            pose_command(
                Vector3::new(0.6, 0.7, 0.0),
                UnitQuaternion::new_unchecked(Quaternion::new(f64::NAN, 0.0, 0.0, 0.0)),
            ),
        )
    });
    c("primary_target_nan_position", || {
        primary_target_refused(
            "NaN position",
            pose_command(Vector3::new(f64::NAN, 0.7, 0.0), UnitQuaternion::identity()),
        )
    });
    c("primary_target_1e300_position", || {
        primary_target_refused(
            "position 1e300",
            pose_command(Vector3::new(1e300, 0.7, 0.0), UnitQuaternion::identity()),
        )
    });
    c("primary_target_inf_velocity", || {
        let mut cmd = pose_command(Vector3::new(0.6, 0.7, 0.0), UnitQuaternion::identity());
        cmd.velocity.x = f64::INFINITY;
        primary_target_refused("velocity inf", cmd);
    });
    c("null_target_short", || {
        refused_unchanged("null target of 3", controller, |c| r(c.set_null_target(&[0.0; 3], &[0.0; 3])))
    });
    c("null_target_nan", || {
        refused_unchanged("null target NaN", controller, |c| {
            r(c.set_null_target(&[0.0, f64::NAN, 0.0, 0.0], &[0.0; 4]))
        })
    });
    c("null_target_qd_inf", || {
        refused_unchanged("null target qd inf", controller, |c| {
            r(c.set_null_target(&[0.0; 4], &[0.0, 0.0, f64::INFINITY, 0.0]))
        })
    });

    // --- step with hostile samples -------------------------------------------------------
    c("step_q_short", || {
        let (t, mut q, qd) = mid();
        q.pop();
        step_refused("q of 3", t, q, qd, DT);
    });
    c("step_q_long", || {
        let (t, mut q, qd) = mid();
        q.push(0.0);
        step_refused("q of 5", t, q, qd, DT);
    });
    c("step_qd_short", || {
        let (t, q, _) = mid();
        step_refused("qd of 1", t, q, vec![0.0], DT);
    });
    c("step_q_nan", || {
        let (t, mut q, qd) = mid();
        q[1] = f64::NAN;
        step_refused("q NaN", t, q, qd, DT);
    });
    c("step_qd_nan", || {
        let (t, q, mut qd) = mid();
        qd[3] = f64::NAN;
        step_refused("qd NaN", t, q, qd, DT);
    });
    c("step_q_inf", || {
        let (t, mut q, qd) = mid();
        q[0] = f64::NEG_INFINITY;
        step_refused("q -inf", t, q, qd, DT);
    });
    c("step_q_1e300", || {
        let (t, mut q, qd) = mid();
        q[2] = 1e300;
        step_refused("q 1e300", t, q, qd, DT);
    });
    c("step_qd_1e300", || {
        let (t, q, mut qd) = mid();
        qd[0] = 1e300;
        step_refused("qd 1e300", t, q, qd, DT);
    });
    c("step_qd_beyond_speed_bound", || {
        let (t, q, mut qd) = mid();
        qd[1] = -2e3;
        step_refused("qd 2e3 rad/s", t, q, qd, DT);
    });
    c("step_dt_zero", || {
        let (t, q, qd) = mid();
        step_refused("dt 0", t, q, qd, 0.0);
    });
    c("step_dt_negative", || {
        let (t, q, qd) = mid();
        step_refused("dt < 0", t, q, qd, -1e-3);
    });
    c("step_dt_nan", || {
        let (t, q, qd) = mid();
        step_refused("dt NaN", t, q, qd, f64::NAN);
    });
    c("step_dt_above_one", || {
        let (t, q, qd) = mid();
        step_refused("dt 1.5", t, q, qd, 1.5);
    });
    c("step_t_nan", || {
        let (_, q, qd) = mid();
        step_refused("t NaN", f64::NAN, q, qd, DT);
    });
    c("step_t_inf", || {
        let (_, q, qd) = mid();
        step_refused("t inf", f64::INFINITY, q, qd, DT);
    });

    // --- evaluate ------------------------------------------------------------------------
    c("evaluate_q_short", || {
        let (t, mut q, qd) = mid();
        q.truncate(2);
        evaluate_refused("q of 2", t, q, qd, |_| {}, FlowScales::ONE);
    });
    c("evaluate_qd_long", || {
        let (t, q, mut qd) = mid();
        qd.push(1.0);
        evaluate_refused("qd of 5", t, q, qd, |_| {}, FlowScales::ONE);
    });
    c("evaluate_q_nan", || {
        let (t, mut q, qd) = mid();
        q[0] = f64::NAN;
        evaluate_refused("q NaN", t, q, qd, |_| {}, FlowScales::ONE);
    });
    c("evaluate_qd_1e300", || {
        let (t, q, mut qd) = mid();
        qd[2] = -1e300;
        evaluate_refused("qd -1e300", t, q, qd, |_| {}, FlowScales::ONE);
    });
    c("evaluate_t_nan", || {
        let (_, q, qd) = mid();
        evaluate_refused("t NaN", f64::NAN, q, qd, |_| {}, FlowScales::ONE);
    });
    c("evaluate_scales_5", || {
        let (t, q, qd) = mid();
        let scales = FlowScales {
            fill: [5.0, 1.0],
            drain: [1.0, 1.0],
        };
        evaluate_refused("fill scale 5", t, q, qd, |_| {}, scales);
    });
    c("evaluate_scales_negative", || {
        let (t, q, qd) = mid();
        let scales = FlowScales {
            fill: [1.0, 1.0],
            drain: [-1.0, 1.0],
        };
        evaluate_refused("drain scale -1", t, q, qd, |_| {}, scales);
    });
    c("evaluate_scales_nan", || {
        let (t, q, qd) = mid();
        let scales = FlowScales {
            fill: [f64::NAN, 1.0],
            drain: [1.0, 1.0],
        };
        evaluate_refused("fill scale NaN", t, q, qd, |_| {}, scales);
    });
    c("evaluate_state_nan", || {
        let (t, q, qd) = mid();
        evaluate_refused("state x̂₂ NaN", t, q, qd, |s| s.null_state[1] = f64::NAN, FlowScales::ONE);
    });
    c("evaluate_state_short", || {
        let (t, q, qd) = mid();
        evaluate_refused("state x̂₂ of 2", t, q, qd, |s| s.null_state = DVector::zeros(2), FlowScales::ONE);
    });
    c("evaluate_valid_is_finite_and_keeps_the_state", || {
        let mut ctl = controller();
        let mut h = Vec::new();
        history(&mut ctl, 0..10, &mut h);
        let mut before = Vec::new();
        push_state(ctl.state(), &mut before);
        let (t, q, qd) = mid();
        let s = ctl.state().clone();
        let mut v = Vec::new();
        push_diag(ctl.evaluate(t, &q, &qd, &s, FlowScales::ONE).expect("a valid evaluation"), &mut v);
        assert_finite("evaluate", &v);
        let mut after = Vec::new();
        push_state(ctl.state(), &mut after);
        assert_same_bits("the state after evaluate", &after, &before);
    });

    // --- set_state -----------------------------------------------------------------------
    c("set_state_null_state_1e300", || {
        set_state_refused("x̂₂ = 1e300", |s| s.null_state.fill(1e300))
    });
    c("set_state_null_state_nan", || {
        set_state_refused("x̂₂ NaN", |s| s.null_state[0] = f64::NAN)
    });
    c("set_state_tank_nan", || {
        set_state_refused("tank NaN", |s| s.tank.energy[0] = f64::NAN)
    });
    c("set_state_tank_below_s_min", || {
        set_state_refused("tank below s_min", |s| s.tank.energy[0] = 0.0)
    });
    c("set_state_unpaid_minus_1e300", || {
        set_state_refused("unpaid −1e300", |s| s.unpaid_energy = -1e300)
    });
    c("set_state_unpaid_nan", || {
        set_state_refused("unpaid NaN", |s| s.unpaid_energy = f64::NAN)
    });
    c("set_state_null_state_short", || {
        set_state_refused("x̂₂ of 3", |s| s.null_state = DVector::zeros(3))
    });
    c("set_state_applied_torque_long", || {
        set_state_refused("applied torque of 6", |s| s.applied_torque = DVector::zeros(6))
    });
    c("set_state_zero_orientation", || {
        set_state_refused("internal orientation zero", |s| {
            s.primary_orientation = Quaternion::new(0.0, 0.0, 0.0, 0.0)
        })
    });
    c("set_state_saturation_energy_inf", || {
        set_state_refused("saturation energy inf", |s| s.saturation_energy = f64::INFINITY)
    });
    c("set_state_own_state_roundtrip", || {
        // Restoring the controller's own state is accepted and changes nothing.
        let mut a = controller();
        let mut ha = Vec::new();
        history(&mut a, 0..10, &mut ha);
        let s = a.state().clone();
        a.set_state(&s).expect("its own state");
        history(&mut a, 10..20, &mut ha);
        let mut b = controller();
        let mut hb = Vec::new();
        history(&mut b, 0..20, &mut hb);
        assert_same_bits("the history with set_state(own state)", &ha, &hb);
    });

    // --- plant_acceleration --------------------------------------------------------------
    c("plant_acceleration_short_tau_ext", || {
        plant_acceleration_refused("tau_ext of 2", Some(vec![0.0; 2]), 4)
    });
    c("plant_acceleration_long_tau_ext", || {
        plant_acceleration_refused("tau_ext of 6", Some(vec![0.0; 6]), 4)
    });
    c("plant_acceleration_nan_tau_ext", || {
        plant_acceleration_refused("tau_ext NaN", Some(vec![f64::NAN, 0.0, 0.0, 0.0]), 4)
    });
    c("plant_acceleration_short_output", || {
        plant_acceleration_refused("qdd of 2", None, 2)
    });
    c("plant_acceleration_long_output", || plant_acceleration_refused("qdd of 6", None, 6));
    c("plant_acceleration_valid_is_finite", || {
        let mut ctl = controller();
        let mut h = Vec::new();
        history(&mut ctl, 0..5, &mut h);
        let mut qdd = DVector::zeros(4);
        if let Some(Err(e)) = ctl.plant_acceleration(Some(&[0.1, 0.0, -0.1, 0.0][..]), &mut qdd).result() {
            panic!("a valid plant_acceleration was refused: {e}");
        }
        assert_finite("plant_acceleration", qdd.as_slice());
    });
    c("plant_acceleration_before_any_evaluation", || {
        let mut ctl = controller();
        let mut qdd = DVector::zeros(4);
        match ctl.plant_acceleration(None, &mut qdd).result() {
            Some(Err(e)) => eprintln!("refused before any evaluation: {e}"),
            _ => assert_finite("plant_acceleration before any evaluation", qdd.as_slice()),
        }
    });

    // --- set_stiffness -------------------------------------------------------------------
    c("set_stiffness_translational_wrong_length", || {
        set_stiffness_refused("3 entries for X, Y", controller, StiffnessCommand::Translational(vec![100.0; 3]))
    });
    c("set_stiffness_joint_wrong_length", || {
        set_stiffness_refused("5 entries for 4 joints", controller, StiffnessCommand::Joint(vec![20.0; 5]))
    });
    c("set_stiffness_negative", || {
        set_stiffness_refused("K1 < 0", controller, StiffnessCommand::Translational(vec![100.0, -1.0]))
    });
    c("set_stiffness_nan", || {
        set_stiffness_refused("K2 NaN", controller, StiffnessCommand::Joint(vec![20.0, 20.0, f64::NAN, 20.0]))
    });
    c("set_stiffness_1e300", || {
        set_stiffness_refused("K1 1e300", controller, StiffnessCommand::Translational(vec![1e300, 100.0]))
    });
    c("set_stiffness_rotational_on_position_task", || {
        set_stiffness_refused("K_o on X, Y", controller, StiffnessCommand::Rotational(Matrix3::identity()))
    });
    c("set_stiffness_rotational_nan", || {
        fn rot() -> Controller {
            controller_with(with_rotation)
        }
        let mut k = Matrix3::identity() * 5.0;
        k[(1, 1)] = f64::NAN;
        set_stiffness_refused("K_o NaN", rot, StiffnessCommand::Rotational(k));
    });
    c("set_stiffness_plus_profile_above_max_gain", || {
        // K_c = 1e9 is the bound itself; with the ±30 N/m profile the stiffness exceeds it.
        set_stiffness_refused("K1 1e9 + profile 30", controller, StiffnessCommand::Translational(vec![1e9, 1e9]))
    });
    c("set_stiffness_valid_lower_takes_effect", || {
        let mut a = controller();
        let mut ha = Vec::new();
        history(&mut a, 0..10, &mut ha);
        a.set_stiffness(2, StiffnessCommand::Joint(vec![10.0; 4]))
            .expect("a lower stiffness");
        history(&mut a, 10..20, &mut ha);
        let mut b = controller();
        let mut hb = Vec::new();
        history(&mut b, 0..20, &mut hb);
        assert_ne!(ha, hb, "the lowered stiffness changed nothing");
        assert_ne!(
            a.diagnostics().null_stiffness,
            b.diagnostics().null_stiffness,
            "the applied K₂ did not change"
        );
    });

    // --- set_params ----------------------------------------------------------------------
    c("set_params_change_coordinates", || {
        set_params_refused("coordinates X only", |p| {
            p.primary.coordinates = vec![Coordinate::X];
            p.primary.target = vec![0.6];
        })
    });
    c("set_params_change_frame", || {
        set_params_refused("frame Target", |p| {
            p.primary.frame = TaskFrame::Target;
            p.primary.target = vec![0.6, 0.7, 0.0];
        })
    });
    c("set_params_change_tank_layout", || {
        set_params_refused("tank per level", |p| p.tank.layout = TankLayout::PerLevel)
    });
    c("set_params_nan_gain", || {
        set_params_refused("K2 NaN", |p| p.null_space.stiffness.constant = Gain::Isotropic(f64::NAN))
    });
    c("set_params_tank_bounds_exclude_the_energy", || {
        set_params_refused("s_max 5 J below the tank's 10 J", |p| {
            p.tank.s_max = 5.0;
            p.tank.initial = 2.0;
        })
    });
    c("set_params_phase_1e7", || {
        set_params_refused("profile phase 1e7 rad", |p| {
            p.null_space.stiffness.variable = Profile::Sinusoid {
                amplitude: 8.0,
                omega: 3.0,
                phase: 1e7,
            }
        })
    });
    c("set_params_valid_raise_pays_the_spring_energy", || {
        // At rest (q fixed, q̇ = 0) the tank does not move; raising K₂c by 5 N m/rad debits
        // ½ x̃₂ᵀ ΔK x̃₂ at the next step.
        let build = |k2: f64| {
            let mut p = params4();
            p.primary.stiffness = Stiffness::constant(100.0);
            p.null_space.stiffness = Stiffness::constant(k2);
            p.tank.initial = 30.0;
            p.tank.kappa = [0.0; 2];
            p.tank.debit_sampling = false;
            p
        };
        let mut ctl = Controller::new(model4(), build(20.0), &q0()).unwrap();
        let q = q0();
        let rest = [0.0; 4];
        let mut energies = Vec::new();
        for k in 0..5 {
            ctl.step(k as f64 * DT, &q, &rest, DT).unwrap();
            energies.push(ctl.state().tank.energy[0]);
        }
        assert!((energies[4] - energies[3]).abs() < 1e-12, "the tank moves at rest: {energies:?}");
        let s = ctl.state().clone();
        let x = &s.null_state - &s.null_target;
        let want = 0.5 * 5.0 * x.norm_squared();
        ctl.set_params(build(25.0)).expect("a valid raise of K₂c");
        let d = ctl.step(5.0 * DT, &q, &rest, DT).unwrap();
        assert!(d.all_finite());
        let paid = energies[4] - ctl.state().tank.energy[0];
        assert!((paid - want).abs() < 1e-9, "the raise debited {paid} J, ½x̃ᵀΔKx̃ = {want} J");
        assert!(
            (ctl.diagnostics().null_stiffness - 25.0).abs() < 1e-12,
            "applied K₂c {}",
            ctl.diagnostics().null_stiffness
        );
    });
    c("set_params_valid_target_takes_effect", || {
        let mut a = controller();
        let mut ha = Vec::new();
        history(&mut a, 0..10, &mut ha);
        let mut p = a.params().clone();
        p.null_space.target = vec![deg(60.0), 0.1, 0.0, 0.0];
        a.set_params(p).expect("a valid null-space target");
        history(&mut a, 10..20, &mut ha);
        let mut b = controller();
        let mut hb = Vec::new();
        history(&mut b, 0..20, &mut hb);
        assert_ne!(a.torque(), b.torque(), "the new null-space target changed nothing");
    });

    // --- RobotModel::new -----------------------------------------------------------------
    c("model_valid_parts_accepted", || {
        let (j, b, f) = planar_parts(4);
        RobotModel::new("planar", j, b, f, "ee", Vector3::new(0.0, -9.81, 0.0)).expect("the planar 4R from its parts");
    });
    c("model_zero_axis", || {
        model_refused("zero axis", |p| p.joints[1].axis = Unit::new_unchecked(Vector3::zeros()))
    });
    c("model_nonunit_axis", || {
        model_refused("axis of norm 2", |p| {
            p.joints[1].axis = Unit::new_unchecked(Vector3::new(0.0, 0.0, 2.0))
        })
    });
    c("model_axis_from_zero_vector", || {
        model_refused("Joint::revolute about zero", |p| {
            p.joints[0] = Joint::revolute("joint1", Isometry3::identity(), Vector3::zeros());
        })
    });
    c("model_nonunit_origin_rotation", || {
        model_refused("origin rotation of norm 2", |p| {
            p.joints[2].origin.rotation = UnitQuaternion::new_unchecked(Quaternion::new(2.0, 0.0, 0.0, 0.0))
        })
    });
    c("model_zero_origin_rotation", || {
        model_refused("origin rotation zero", |p| p.joints[2].origin.rotation = zero_quaternion())
    });
    c("model_nan_origin", || {
        model_refused("origin NaN", |p| {
            p.joints[1].origin.translation = Translation3::new(f64::NAN, 0.0, 0.0)
        })
    });
    c("model_limits_both_plus_inf", || {
        model_refused("limits lower = upper = +inf", |p| {
            p.joints[0].limits.lower = f64::INFINITY;
            p.joints[0].limits.upper = f64::INFINITY;
        })
    });
    c("model_limits_both_minus_inf", || {
        model_refused("limits lower = upper = −inf", |p| {
            p.joints[0].limits.lower = f64::NEG_INFINITY;
            p.joints[0].limits.upper = f64::NEG_INFINITY;
        })
    });
    c("model_limits_lower_above_upper", || {
        model_refused("lower > upper", |p| {
            p.joints[3].limits.lower = 1.0;
            p.joints[3].limits.upper = -1.0;
        })
    });
    c("model_limits_nan", || {
        model_refused("upper NaN", |p| p.joints[3].limits.upper = f64::NAN)
    });
    c("model_velocity_limit_negative", || {
        model_refused("velocity < 0", |p| p.joints[2].limits.velocity = -1.0)
    });
    c("model_nan_tip_placement", || {
        model_refused("tip placement NaN", |p| {
            let ee = p.frames.len() - 1;
            p.frames[ee].placement.translation = Translation3::new(f64::NAN, 0.0, 0.0);
        })
    });
    c("model_nonunit_frame_rotation", || {
        model_refused("tip rotation of norm 3", |p| {
            let ee = p.frames.len() - 1;
            p.frames[ee].placement.rotation = UnitQuaternion::new_unchecked(Quaternion::new(3.0, 0.0, 0.0, 0.0));
        })
    });
    c("model_negative_mass", || model_refused("mass < 0", |p| p.bodies[1].mass = -0.5));
    c("model_nan_mass", || model_refused("mass NaN", |p| p.bodies[1].mass = f64::NAN));
    c("model_nan_inertia", || {
        model_refused("inertia NaN", |p| p.bodies[2].inertia[(1, 1)] = f64::NAN)
    });
    c("model_indefinite_inertia", || {
        model_refused("inertia < 0", |p| p.bodies[2].inertia = Matrix3::identity() * -1.0)
    });
    c("model_nan_com", || model_refused("com NaN", |p| p.bodies[0].com.y = f64::NAN));
    c("model_nan_gravity", || model_refused("gravity NaN", |p| p.gravity.y = f64::NAN));
    c("model_unknown_tip", || {
        model_refused("no frame 'ee'", |p| p.frames.retain(|f| f.name != "ee"))
    });
    c("model_frame_on_missing_body", || {
        model_refused("frame on body 9", |p| p.frames[1].body = Some(9))
    });
    c("model_bodies_count_mismatch", || {
        model_refused("3 bodies for 4 joints", |p| {
            p.bodies.pop();
        })
    });
    c("model_no_joints", || {
        model_refused("no joint", |p| {
            p.joints.clear();
            p.bodies.clear();
            p.frames.retain(|f| f.body.is_none());
            p.frames.push(Frame {
                name: "ee".into(),
                body: None,
                placement: Isometry3::identity(),
            });
        })
    });
    c("model_with_gravity_nan", || {
        match RobotModel::planar_4r().with_gravity(Vector3::new(0.0, f64::NAN, 0.0)).model() {
            Err(e) => eprintln!("refused: {e}"),
            Ok(m) => panic!(
                "with_gravity(NaN) was accepted silently: the model's gravity is {:?}",
                m.gravity().as_slice()
            ),
        }
    });
    c("model_with_gravity_inf", || {
        match RobotModel::planar_4r().with_gravity(Vector3::new(f64::INFINITY, 0.0, 0.0)).model() {
            Err(e) => eprintln!("refused: {e}"),
            Ok(m) => panic!(
                "with_gravity(inf) was accepted silently: the model's gravity is {:?}",
                m.gravity().as_slice()
            ),
        }
    });

    // --- dynamics ------------------------------------------------------------------------
    c("dynamics_mass_matrix_short_q", || {
        dynamics_refused("q of 3", Data::new(&RobotModel::planar_4r()), |m, d| {
            r(passive_impedance::dynamics::mass_matrix(m, d, &[0.0; 3]))
        })
    });
    c("dynamics_inverse_dynamics_short_qdd", || {
        dynamics_refused("qdd of 2", Data::new(&RobotModel::planar_4r()), |m, d| {
            r(passive_impedance::dynamics::inverse_dynamics(m, d, &q0(), &[0.0; 4], &[0.0; 2]))
        })
    });
    c("dynamics_forward_dynamics_nan_tau", || {
        dynamics_refused("tau NaN", Data::new(&RobotModel::planar_4r()), |m, d| {
            r(passive_impedance::dynamics::forward_dynamics(
                m,
                d,
                &q0(),
                &[0.0; 4],
                &[f64::NAN, 0.0, 0.0, 0.0],
            ))
        })
    });
    c("dynamics_kinetic_energy_long_qd", || {
        dynamics_refused("qd of 5", Data::new(&RobotModel::planar_4r()), |m, d| {
            r(passive_impedance::dynamics::kinetic_energy(m, d, &q0(), &[0.0; 5]))
        })
    });
    c("dynamics_forward_kinematics_short_qd", || {
        dynamics_refused("qd of 1", Data::new(&RobotModel::planar_4r()), |m, d| {
            r(passive_impedance::dynamics::forward_kinematics(m, d, &q0(), Some(&[0.0])))
        })
    });
    c("dynamics_gravity_torque_inf_q", || {
        dynamics_refused("q inf", Data::new(&RobotModel::planar_4r()), |m, d| {
            r(passive_impedance::dynamics::gravity_torque(m, d, &[f64::INFINITY, 0.0, 0.0, 0.0]))
        })
    });
    c("dynamics_jacobian_data_of_another_model", || {
        dynamics_refused("Data of a 3R arm", Data::new(&planar_model(3)), |m, d| {
            r(passive_impedance::dynamics::jacobian(m, d, &q0()))
        })
    });
    c("dynamics_compute_all_terms_data_of_another_model", || {
        dynamics_refused("Data of a 6R arm", Data::new(&planar_model(6)), |m, d| {
            r(passive_impedance::dynamics::compute_all_terms(m, d, &q0(), &[0.0; 4]))
        })
    });
    c("dynamics_coriolis_data_of_another_model", || {
        dynamics_refused("Data of a 3R arm", Data::new(&planar_model(3)), |m, d| {
            r(passive_impedance::dynamics::coriolis_matrix(m, d, &q0(), &[0.0; 4]))
        })
    });

    // --- RapierSim -----------------------------------------------------------------------
    c("sim_add_arm_nan_base", || {
        add_arm_refused("base NaN", |s| s.options.base[1] = f64::NAN)
    });
    c("sim_add_arm_radius_zero", || {
        add_arm_refused("link radius 0", |s| s.options.link_radius = 0.0)
    });
    c("sim_add_arm_armature_negative", || {
        add_arm_refused("armature < 0", |s| s.options.armature = -1.0)
    });
    c("sim_add_arm_brake_negative", || {
        add_arm_refused("Brake −20", |s| s.reaction = FaultReaction::Brake { damping: -20.0 })
    });
    c("sim_add_arm_brake_nan", || {
        add_arm_refused("Brake NaN", |s| s.reaction = FaultReaction::Brake { damping: f64::NAN })
    });
    c("sim_add_arm_push_body_past_last_link", || {
        add_arm_refused("push on body 4 of 4", |s| {
            s.pushes = vec![ResolvedPush { body: 4, ..good_push() }];
        })
    });
    c("sim_add_arm_push_nan_direction", || {
        add_arm_refused("push direction NaN", |s| {
            s.pushes = vec![ResolvedPush {
                direction: Vector3::new(f64::NAN, 0.0, 0.0),
                ..good_push()
            }];
        })
    });
    c("sim_add_arm_push_nan_point", || {
        add_arm_refused("push point NaN", |s| {
            s.pushes = vec![ResolvedPush {
                point: Vector3::new(0.0, f64::NAN, 0.0),
                ..good_push()
            }];
        })
    });
    c("sim_add_arm_push_peak_1e300", || {
        add_arm_refused("push peak 1e300", |s| {
            s.pushes = vec![ResolvedPush {
                peak: 1e300,
                ..good_push()
            }]
        })
    });
    c("sim_add_arm_q0_nan", || add_arm_refused("q0 NaN", |s| s.q0[0] = f64::NAN));
    c("sim_add_arm_qd0_short", || add_arm_refused("qd0 of 2", |s| s.qd0 = vec![0.0; 2]));
    c("sim_add_arm_params_nan", || {
        add_arm_refused("K1 NaN", |s| s.params.primary.stiffness.constant = Gain::Isotropic(f64::NAN))
    });
    c("sim_add_arm_gravity_mismatch", || {
        add_arm_refused("model gravity along z", |s| {
            s.model = Arc::new(RobotModel::planar_4r().with_gravity(Vector3::new(0.0, 0.0, -9.81)).model().unwrap());
        })
    });
    c("sim_hand_force_body_past_last_link", || {
        sim_field_not_applied("hand force on body 4 of 4", |s| {
            let refused = s.set_hand_forces(
                0,
                vec![HandForce {
                    body: 4,
                    point: Vector3::zeros(),
                    force: Vector3::new(0.0, 5.0, 0.0),
                }],
            );
            assert!(refused.is_err(), "a hand force on body 4 of 4 was accepted");
        })
    });
    c("sim_hand_force_nan", || {
        sim_field_not_applied("hand force NaN", |s| {
            let refused = s.set_hand_forces(
                0,
                vec![HandForce {
                    body: 1,
                    point: Vector3::zeros(),
                    force: Vector3::new(f64::NAN, 0.0, 0.0),
                }],
            );
            assert!(refused.is_err(), "a NaN hand force was accepted");
        })
    });
    c("sim_push_field_body_past_last_link", || {
        sim_field_not_applied("push on body 7 of 4", |s| {
            let refused = s.add_push(0, ResolvedPush { body: 7, ..good_push() });
            assert!(refused.is_err(), "a push on body 7 of 4 was accepted");
        })
    });
    c("sim_add_obstacle_nan_position", || {
        add_obstacle_refused("position NaN", ball(0.1, [f64::NAN, 0.0, 0.0]))
    });
    c("sim_add_obstacle_zero_radius", || {
        add_obstacle_refused("radius 0", ball(0.0, [1.0, 1.0, 0.0]))
    });
    c("sim_add_obstacle_nan_rotation", || {
        let mut o = Obstacle::fixed(
            ObstacleShape::Cuboid {
                half_extents: [0.1, 0.1, 0.1],
            },
            [1.0, 1.0, 0.0],
        );
        o.rpy = [0.0, f64::NAN, 0.0];
        add_obstacle_refused("rpy NaN", o);
    });
    c("sim_add_obstacle_zero_normal", || {
        add_obstacle_refused(
            "half space of normal 0",
            Obstacle::fixed(ObstacleShape::HalfSpace { normal: [0.0; 3] }, [0.0, -1.0, 0.0]),
        )
    });
    c("sim_add_obstacle_script_nan_time", || {
        let mut o = ball(0.1, [1.0, 1.0, 0.0]);
        o.script = vec![PoseWaypoint {
            t: f64::NAN,
            position: [1.0, 1.0, 0.0],
            rpy: [0.0; 3],
        }];
        add_obstacle_refused("script t NaN", o);
    });

    // --- the plugin: its configuration ---------------------------------------------------
    c("plugin_runs_are_reproducible", || {
        let (a, b, arms) = two_arm_runs(nothing, nothing, false);
        for &e in &arms {
            assert_arm_sane(a.world(), e, "reproducible");
            assert_same_bits("two identical runs", &arm_bits(a.world(), e), &arm_bits(b.world(), e));
        }
        assert!(a.msgs.is_empty(), "messages in a valid run: {:?}", a.msgs);
    });
    c("plugin_fixed_period_zero", || {
        config_refused_at_start("control_period 0 (FixedUpdate)", true, |c| c.control_period = 0.0)
    });
    c("plugin_fixed_period_nan", || {
        config_refused_at_start("control_period NaN (FixedUpdate)", true, |c| c.control_period = f64::NAN)
    });
    c("plugin_fixed_period_negative", || {
        config_refused_at_start("control_period −1e-3 (FixedUpdate)", true, |c| c.control_period = -1e-3)
    });
    c("plugin_fixed_period_5s", || {
        config_refused_at_start("control_period 5 s (FixedUpdate)", true, |c| c.control_period = 5.0)
    });
    c("plugin_period_zero", || {
        config_refused_at_start("control_period 0", false, |c| c.control_period = 0.0)
    });
    c("plugin_period_nan", || {
        config_refused_at_start("control_period NaN", false, |c| c.control_period = f64::NAN)
    });
    c("plugin_gravity_nan", || {
        config_refused_at_start("gravity (0, NaN, 0)", false, |c| c.gravity.y = f64::NAN)
    });
    c("plugin_substeps_zero", || {
        config_refused_at_start("substeps 0", false, |c| c.substeps = 0)
    });
    c("plugin_solver_iterations_zero", || {
        config_refused_at_start("solver_iterations 0", false, |c| c.solver_iterations = 0)
    });
    c("plugin_fault_reaction_negative", || {
        config_refused_at_start("fault_reaction Brake −20", false, |c| {
            c.fault_reaction = FaultReaction::Brake { damping: -20.0 }
        })
    });
    c("plugin_later_period_nan", || {
        config_refused_later("control_period NaN", |c| c.control_period = f64::NAN)
    });
    c("plugin_later_period_negative", || {
        config_refused_later("control_period −1e-3", |c| c.control_period = -1e-3)
    });
    c("plugin_later_period_5s", || {
        config_refused_later("control_period 5 s", |c| c.control_period = 5.0)
    });
    c("plugin_later_gravity_nan", || {
        config_refused_later("gravity (0, NaN, 0)", |c| c.gravity.y = f64::NAN)
    });
    c("plugin_later_substeps_zero", || {
        config_refused_later("substeps 0", |c| c.substeps = 0)
    });
    c("plugin_later_solver_iterations_zero", || {
        config_refused_later("solver_iterations 0", |c| c.solver_iterations = 0)
    });
    c("plugin_later_fault_reaction_nan", || {
        config_refused_later("fault_reaction Brake NaN", |c| {
            c.fault_reaction = FaultReaction::Brake { damping: f64::NAN }
        })
    });

    // --- the plugin: fault reactions -----------------------------------------------------
    c("plugin_reaction_negative_at_spawn", || {
        plugin_refused(
            "ArmFaultReaction Brake −20 at spawn",
            reaction_at_spawn(FaultReaction::Brake { damping: -20.0 }),
            nothing,
            true,
        )
    });
    c("plugin_reaction_nan_at_spawn", || {
        plugin_refused(
            "ArmFaultReaction Brake NaN at spawn",
            reaction_at_spawn(FaultReaction::Brake { damping: f64::NAN }),
            nothing,
            true,
        )
    });
    c("plugin_reaction_negative_after_spawn", || {
        plugin_refused(
            "ArmFaultReaction Brake −20 after spawn",
            nothing,
            reaction_at_spawn(FaultReaction::Brake { damping: -20.0 }),
            true,
        )
    });
    c("plugin_reaction_nan_after_spawn", || {
        plugin_refused(
            "ArmFaultReaction Brake NaN after spawn",
            nothing,
            reaction_at_spawn(FaultReaction::Brake { damping: f64::NAN }),
            true,
        )
    });

    // --- the plugin: pushes and hand forces ----------------------------------------------
    c("plugin_push_body_n_at_spawn", || {
        plugin_refused(
            "push on body 4 at spawn",
            pushes_on(vec![ResolvedPush { body: 4, ..good_push() }]),
            nothing,
            false,
        )
    });
    c("plugin_push_body_n_after_spawn", || {
        plugin_refused(
            "push on body 4 after spawn",
            nothing,
            pushes_on(vec![ResolvedPush { body: 4, ..good_push() }]),
            false,
        )
    });
    c("plugin_push_nan_direction_at_spawn", || {
        plugin_refused(
            "push direction NaN at spawn",
            pushes_on(vec![ResolvedPush {
                direction: Vector3::new(0.0, f64::NAN, 0.0),
                ..good_push()
            }]),
            nothing,
            false,
        )
    });
    c("plugin_push_nan_direction_after_spawn", || {
        plugin_refused(
            "push direction NaN after spawn",
            nothing,
            pushes_on(vec![ResolvedPush {
                direction: Vector3::new(0.0, f64::NAN, 0.0),
                ..good_push()
            }]),
            false,
        )
    });
    c("plugin_push_peak_1e300_at_spawn", || {
        plugin_refused(
            "push peak 1e300 at spawn",
            pushes_on(vec![ResolvedPush {
                peak: 1e300,
                ..good_push()
            }]),
            nothing,
            false,
        )
    });
    c("plugin_push_peak_1e300_after_spawn", || {
        plugin_refused(
            "push peak 1e300 after spawn",
            nothing,
            pushes_on(vec![ResolvedPush {
                peak: 1e300,
                ..good_push()
            }]),
            false,
        )
    });
    fn hand(body: usize, force: Vector3<f64>) -> Vec<HandForce> {
        vec![HandForce {
            body,
            point: Vector3::new(0.1, 0.0, 0.0),
            force,
        }]
    }
    c("plugin_hand_body_n_at_spawn", || {
        plugin_refused(
            "hand on body 4 at spawn",
            hands_on(hand(4, Vector3::new(0.0, 5.0, 0.0))),
            nothing,
            false,
        )
    });
    c("plugin_hand_body_n_after_spawn", || {
        plugin_refused(
            "hand on body 4 after spawn",
            nothing,
            hands_on(hand(4, Vector3::new(0.0, 5.0, 0.0))),
            false,
        )
    });
    c("plugin_hand_nan_force_at_spawn", || {
        plugin_refused(
            "hand force NaN at spawn",
            hands_on(hand(2, Vector3::new(f64::NAN, 0.0, 0.0))),
            nothing,
            false,
        )
    });
    c("plugin_hand_nan_force_after_spawn", || {
        plugin_refused(
            "hand force NaN after spawn",
            nothing,
            hands_on(hand(2, Vector3::new(f64::NAN, 0.0, 0.0))),
            false,
        )
    });
    c("plugin_hand_force_1e300_after_spawn", || {
        plugin_refused(
            "hand force 1e300 after spawn",
            nothing,
            hands_on(hand(2, Vector3::new(0.0, 1e300, 0.0))),
            false,
        )
    });
    c("plugin_hand_nan_point_after_spawn", || {
        plugin_refused(
            "hand point NaN after spawn",
            nothing,
            hands_on(vec![HandForce {
                body: 1,
                point: Vector3::new(f64::NAN, 0.0, 0.0),
                force: Vector3::new(0.0, 5.0, 0.0),
            }]),
            false,
        )
    });
    c("plugin_valid_push_leaves_the_other_arm_alone", || {
        // A valid push on the first arm: the first arm moves differently, the second does not.
        let (a, b, arms) = two_arm_runs(nothing, pushes_on(vec![ResolvedPush { peak: 30.0, ..good_push() }]), false);
        assert!(a.messages_for(Some(arms[0])).is_empty(), "a valid push was reported: {:?}", a.msgs);
        assert_ne!(
            arm_bits(a.world(), arms[0]),
            arm_bits(b.world(), arms[0]),
            "the valid push did nothing"
        );
        assert_same_bits("the other arm", &arm_bits(a.world(), arms[1]), &arm_bits(b.world(), arms[1]));
        assert_arm_sane(a.world(), arms[0], "pushed arm");
    });

    // --- the plugin: target commands -----------------------------------------------------
    c("plugin_target_zero_quaternion", || {
        plugin_refused_running(
            "TargetCommand with a zero quaternion",
            target_on(TargetCommand {
                primary: Some(pose_command(Vector3::new(0.6, 0.7, 0.0), zero_quaternion())),
                null: None,
            }),
        )
    });
    c("plugin_target_nan_position", || {
        plugin_refused_running(
            "TargetCommand with a NaN position",
            target_on(TargetCommand {
                primary: Some(pose_command(Vector3::new(f64::NAN, 0.7, 0.0), UnitQuaternion::identity())),
                null: None,
            }),
        )
    });
    c("plugin_target_null_wrong_length", || {
        plugin_refused_running(
            "TargetCommand with a null target of 3",
            target_on(TargetCommand {
                primary: None,
                null: Some((vec![0.0; 3], vec![0.0; 3])),
            }),
        )
    });
    c("plugin_target_valid_takes_effect", || {
        let (a, b, arms) = two_arm_runs(
            nothing,
            target_on(TargetCommand {
                primary: Some(PoseCommand::at_rest(Vector3::new(0.5, 0.8, 0.0), UnitQuaternion::identity())),
                null: None,
            }),
            false,
        );
        assert!(a.world().get::<ArmFaulted>(arms[0]).is_none(), "a valid target faulted the arm");
        assert!(
            a.messages_for(Some(arms[0])).is_empty(),
            "a valid target was reported: {:?}",
            a.msgs
        );
        assert_ne!(
            arm_bits(a.world(), arms[0]),
            arm_bits(b.world(), arms[0]),
            "the valid target did nothing"
        );
        assert_arm_sane(a.world(), arms[0], "retargeted arm");
    });

    // --- the plugin: controller parameters after spawn -----------------------------------
    c("plugin_params_invalid_after_spawn", || {
        plugin_refused_running(
            "ArmControllerParams with K2 NaN",
            arm_params_on(|p| p.null_space.stiffness.constant = Gain::Isotropic(f64::NAN)),
        )
    });
    c("plugin_params_changed_coordinates_after_spawn", || {
        plugin_refused_running(
            "ArmControllerParams with coordinates X only",
            arm_params_on(|p| {
                p.primary.coordinates = vec![Coordinate::X];
                p.primary.target = vec![0.6];
            }),
        )
    });
    c("plugin_params_valid_after_spawn_take_effect", || {
        let (a, b, arms) = two_arm_runs(
            nothing,
            arm_params_on(|p| p.null_space.target = vec![deg(60.0), 0.2, 0.0, 0.0]),
            false,
        );
        assert!(a.world().get::<ArmFaulted>(arms[0]).is_none(), "valid parameters faulted the arm");
        assert!(
            a.messages_for(Some(arms[0])).is_empty(),
            "valid parameters were reported: {:?}",
            a.msgs
        );
        let (ta, tb) = (
            &a.world().get::<JointTorques>(arms[0]).unwrap().0,
            &b.world().get::<JointTorques>(arms[0]).unwrap().0,
        );
        assert_ne!(ta, tb, "the new null-space target did not change the torque");
        assert_arm_sane(a.world(), arms[0], "re-parametrised arm");
        assert_same_bits("the other arm", &arm_bits(a.world(), arms[1]), &arm_bits(b.world(), arms[1]));
    });

    // --- the plugin: spawning arms -------------------------------------------------------
    c("plugin_arm_params_nan_at_spawn", || {
        arm_spawn_refused("K1 NaN", |e| {
            let mut p = params4();
            p.primary.stiffness.constant = Gain::Isotropic(f64::NAN);
            e.insert(ArmControllerParams(p));
        })
    });
    c("plugin_arm_radius_zero_at_spawn", || {
        arm_spawn_refused("link radius 0", |e| {
            e.insert(ArmParamsComponent(ArmParams {
                base: BASES[1],
                link_radius: 0.0,
                armature: 0.0,
            }));
        })
    });
    c("plugin_arm_base_nan_at_spawn", || {
        arm_spawn_refused("base NaN", |e| {
            e.insert(ArmParamsComponent(ArmParams {
                base: [f64::NAN, 0.0, 1.0],
                ..Default::default()
            }));
        })
    });
    c("plugin_arm_initial_state_short", || {
        arm_spawn_refused("initial q of 3", |e| {
            e.insert(InitialJointState::at_rest(vec![0.0; 3]));
        })
    });
    c("plugin_arm_initial_state_nan", || {
        arm_spawn_refused("initial qd NaN", |e| {
            e.insert(InitialJointState {
                q: q0(),
                qd: vec![f64::NAN, 0.0, 0.0, 0.0],
            });
        })
    });

    // --- the plugin: obstacles -----------------------------------------------------------
    c("plugin_obstacle_nan_position", || {
        obstacle_refused("ObstacleCollider at NaN", ball(0.1, [f64::NAN, 3.0, 0.0]), None)
    });
    c("plugin_obstacle_zero_radius", || {
        obstacle_refused("ObstacleCollider of radius 0", ball(0.0, [3.0, 3.0, 0.0]), None)
    });
    c("plugin_obstacle_nan_rotation", || {
        let mut o = ball(0.1, [3.0, 3.0, 0.0]);
        o.rpy[2] = f64::NAN;
        obstacle_refused("ObstacleCollider with rpy NaN", o, None);
    });
    c("plugin_obstacle_pose_1e300_at_spawn", || {
        obstacle_refused(
            "ObstaclePose at 1e300",
            ball(0.1, [0.0; 3]),
            Some(Isometry3::translation(1e300, 0.0, 0.0)),
        )
    });
    c("plugin_obstacle_pose_nan_at_spawn", || {
        obstacle_refused(
            "ObstaclePose at NaN",
            ball(0.1, [0.0; 3]),
            Some(Isometry3::translation(3.0, f64::NAN, 0.0)),
        )
    });
    c("plugin_obstacle_pose_nonunit_at_spawn", || {
        let pose = Isometry3::from_parts(
            Translation3::new(3.0, 3.0, 0.0),
            UnitQuaternion::new_unchecked(Quaternion::new(2.0, 0.0, 0.0, 0.0)),
        );
        obstacle_refused("ObstaclePose with a rotation of norm 2", ball(0.1, [0.0; 3]), Some(pose));
    });
    c("plugin_obstacle_pose_1e300_after_spawn", || {
        obstacle_pose_refused("ObstaclePose to 1e300", Isometry3::translation(1e300, 3.0, 0.0))
    });
    c("plugin_obstacle_pose_nan_after_spawn", || {
        obstacle_pose_refused("ObstaclePose to NaN", Isometry3::translation(3.0, f64::NAN, 0.0))
    });
    c("plugin_obstacle_pose_nonunit_after_spawn", || {
        let pose = Isometry3::from_parts(
            Translation3::new(3.0, 3.0, 0.0),
            UnitQuaternion::new_unchecked(Quaternion::new(2.0, 0.0, 0.0, 0.0)),
        );
        obstacle_pose_refused("ObstaclePose with a rotation of norm 2", pose);
    });
    c("plugin_obstacle_pose_zero_rotation_after_spawn", || {
        let pose = Isometry3::from_parts(Translation3::new(3.0, 3.0, 0.0), zero_quaternion());
        obstacle_pose_refused("ObstaclePose with a zero quaternion", pose);
    });

    // --- the plugin: the app's writes to runtime components, despawns --------------------
    c("plugin_joint_state_short", || joint_state_replaced("JointState of 2", 2));
    c("plugin_joint_state_long", || joint_state_replaced("JointState of 7", 7));
    c("plugin_joint_torques_short", || {
        runtime_replaced("JointTorques of 2", |w, e| {
            w.entity_mut(e).insert(JointTorques(DVector::zeros(2)));
        })
    });
    c("plugin_arm_sample_of_the_panda", || {
        runtime_replaced("ArmSample of 7", |w, e| {
            w.entity_mut(e).insert(ArmSample(Sample::zeros(7)));
        })
    });
    c("plugin_arm_ledger_of_the_panda", || {
        runtime_replaced("ArmLedger of 7", |w, e| {
            w.entity_mut(e).insert(ArmLedger(passive_impedance::EnergyLedger::new(7)));
        })
    });
    c("plugin_arm_wrench_of_another_model", || {
        runtime_replaced("ArmWrench of a 2-joint chain", |w, e| {
            let other = passive_impedance::RobotModel::from_urdf_file(
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/panda_arm.urdf"),
                "panda_hand_tcp",
            )
            .unwrap();
            w.entity_mut(e).insert(ArmWrench(passive_impedance::ExternalWrench::new(&other, 0)));
        })
    });
    c("plugin_arm_controller_of_another_model", || {
        runtime_replaced("ArmController of the Panda", |w, e| {
            let panda = Arc::new(
                passive_impedance::RobotModel::from_urdf_file(
                    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/panda_arm.urdf"),
                    "panda_hand_tcp",
                )
                .unwrap(),
            );
            let mut p = ControllerParams::default();
            p.null_space.target = vec![0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0];
            p.primary.target = vec![0.4, 0.0, 0.4];
            let c = Controller::new(panda, p, &[0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0]).unwrap();
            w.entity_mut(e).insert(ArmController(c));
        })
    });
    c("plugin_despawn_arm_mid_run", || {
        let mut h = Harness::new(plugin_config());
        let keep = h.spawn_arm(BASES[0]);
        h.run(3);
        let counts = h.counts();
        let gone = h.spawn_arm(BASES[1]);
        h.run(5);
        assert_ne!(h.counts(), counts, "the second arm added nothing to the world");
        h.world_mut().entity_mut(gone).despawn();
        h.run(5);
        assert_eq!(h.counts(), counts, "(bodies, colliders) after the arm's despawn");
        let mut links = h.world_mut().query::<&ArmLink>();
        assert_eq!(links.iter(h.world()).count(), 4, "the despawned arm's links are left");
        assert_arm_sane(h.world(), keep, "the arm left");
    });
    c("plugin_despawn_faulted_arm_mid_run", || {
        let mut h = Harness::new(plugin_config());
        let keep = h.spawn_arm(BASES[0]);
        h.run(3);
        let counts = h.counts();
        let gone = h.spawn_arm(BASES[1]);
        h.run(3);
        force_fault(h.world_mut(), gone);
        h.run(3);
        h.world_mut().entity_mut(gone).despawn();
        h.run(5);
        assert_eq!(h.counts(), counts, "(bodies, colliders) after the faulted arm's despawn");
        assert_arm_sane(h.world(), keep, "the arm left");
    });
    c("plugin_despawn_failed_arm", || {
        let mut h = Harness::new(plugin_config());
        let keep = h.spawn_arm(BASES[0]);
        let mut p = params4();
        p.null_space.drift_gain = f64::NAN;
        let bad = h.world_mut().spawn((Arm::new(model4()), ArmControllerParams(p))).id();
        h.run(3);
        let counts = h.counts();
        h.world_mut().entity_mut(bad).despawn();
        h.run(5);
        assert_eq!(h.counts(), counts, "(bodies, colliders) after the failed arm's despawn");
        assert_arm_sane(h.world(), keep, "the arm left");
    });
    c("plugin_despawn_fixed_obstacle_mid_run", || {
        obstacle_despawned("fixed obstacle", None)
    });
    c("plugin_despawn_kinematic_obstacle_mid_run", || {
        obstacle_despawned("kinematic obstacle", Some(Isometry3::translation(3.0, 3.0, 0.0)))
    });

    v
}
