//! Hostile values from code (and crafted files in the folders the crate reads back) through
//! campaigns, the CSV and output sinks, people, push trains and profiles, each with the contract
//! it must keep: no panic or hang, no file outside the output folder, a refusal that names the
//! field, nothing silently ignored. (Found by adversarial reviews.)

#[cfg(all(feature = "sweep", feature = "rapier"))]
use passive_impedance::Campaign;
use passive_impedance::prelude::*;
#[cfg(feature = "sweep")]
use passive_impedance::{CaseResult, CaseRow, cases_csv};
use passive_impedance::{CsvWriter, FigureKind, OutputWriter, Recorder, RunFeatures, RunInfo, RunSink, SummaryBuilder, csv_row_values};
#[cfg(feature = "rapier")]
use std::path::Path;
#[cfg(all(feature = "sweep", feature = "rapier"))]
use std::path::PathBuf;

#[cfg(all(feature = "sweep", feature = "rapier"))]
fn sweep_file(dir: &Path, name: &str, scenes: &[&str], body: &str) -> PathBuf {
    let scenes: Vec<String> = scenes
        .iter()
        .map(|s| format!("{:?}", Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(s)))
        .collect();
    let text = format!("Sweep(name: \"{name}\", scenes: [{}], {body})\n", scenes.join(", "));
    let path = dir.join(format!("{name}.ron"));
    std::fs::write(&path, text).unwrap();
    path
}

#[cfg(all(feature = "sweep", feature = "rapier"))]
fn refused_field(path: &Path) -> String {
    match Campaign::load(path) {
        Ok(c) => panic!("accepted a sweep of {} cases", c.len()),
        Err(e) => e.field,
    }
}

#[cfg(all(feature = "sweep", feature = "rapier"))]
#[test]
fn a_campaign_varies_each_thing_once_and_names_each_scene_and_variant_once() {
    // A second entry for the same parameter overwrote the first in every case, while cases.csv
    // recorded the first's value (case 0: kappa = 0.2 recorded, 0.92 run).
    let tmp = tempfile::tempdir().unwrap();
    let one = ["push_train.ron"];
    for (name, scenes, body, field) in [
        (
            "kappa_twice",
            &one[..],
            "samples: 1, seed: 1, vary: [Grid(param: Kappa, values: [0.2, 0.4]), Uniform(param: Kappa, low: 0.9, high: 0.95)], duration: 0.02",
            "vary[1]",
        ),
        (
            "seed_twice",
            &one[..],
            "samples: 1, seed: 1, vary: [PushSeed, PushSeed], duration: 0.02",
            "vary[1]",
        ),
        (
            "scene_twice",
            &["push_train.ron", "push_train.ron"][..],
            "samples: 1, seed: 1, vary: [PushSeed], duration: 0.02",
            "scenes[1]",
        ),
        (
            // no_refill sets κ = 0 itself: its rows had shown the sweep's κ.
            "kappa_a_variant_sets",
            &one[..],
            "samples: 1, seed: 1, vary: [PushSeed, Grid(param: Kappa, values: [0.2, 0.4])], duration: 0.02",
            "vary[1]",
        ),
        (
            "kappa_a_selected_variant_sets",
            &one[..],
            "samples: 1, seed: 1, variants: [\"tank_off\", \"no_refill\"], vary: [Uniform(param: Kappa, low: 0.1, high: 0.9)], duration: 0.02",
            "vary[0]",
        ),
        (
            "variant_twice",
            &one[..],
            "samples: 1, seed: 1, vary: [PushSeed], variants: [\"refill\", \"refill\"], duration: 0.02",
            "variants[1]",
        ),
    ] {
        assert_eq!(refused_field(&sweep_file(tmp.path(), name, scenes, body)), field, "{name}");
    }
    // Two different parameters are still two axes.
    let ok = sweep_file(
        tmp.path(),
        "two_axes",
        &one,
        "samples: 1, seed: 1, variants: [\"refill\"], vary: [Grid(param: Kappa, values: [0.2, 0.4]), Uniform(param: SMax, low: 2.0, high: 3.0)], duration: 0.02",
    );
    assert_eq!(Campaign::load(ok).unwrap().len(), 2);
}

#[cfg(all(feature = "sweep", feature = "rapier"))]
#[test]
fn a_case_past_the_last_is_none() {
    // case(1e9) of a two-case campaign returned a Case with index 1e9 that run_case ran.
    let tmp = tempfile::tempdir().unwrap();
    let c = Campaign::load(sweep_file(
        tmp.path(),
        "small",
        &["push_train.ron"],
        "samples: 2, seed: 3, vary: [PushSeed], duration: 0.02",
    ))
    .unwrap();
    assert_eq!(c.len(), 2);
    assert_eq!(c.case(1).map(|k| k.index), Some(1));
    for k in [2, 1_000_000_000, usize::MAX] {
        assert!(c.case(k).is_none(), "case {k}");
    }
    // The campaign is read, not edited: its name (the output folder) is the one load checked.
    assert_eq!(c.sweep().name, "small");
    assert_eq!(c.scenes().len(), 1);
    assert_eq!(c.id().len(), 16);
}

#[cfg(feature = "sweep")]
fn row(variant: &str) -> CaseRow {
    CaseRow {
        variant: variant.into(),
        made: Some(0.0),
        made_engine: None,
        made_controller: None,
        tank_min: None,
        unpaid: None,
        final_primary_error: None,
        final_null_error: None,
        fault: String::new(),
        wall_seconds: 0.1,
        human: None,
    }
}

#[cfg(feature = "sweep")]
#[test]
fn cases_csv_refuses_values_that_are_not_its_columns_and_guards_formulas() {
    // Three values under one column gave rows of 15 fields under a 13-field header.
    let case = |values: Vec<(&str, &str)>, variant: &str| CaseResult {
        sweep_id: "x".into(),
        index: 0,
        seed: 1,
        scene: "s".into(),
        values: values.into_iter().map(|(n, v)| (n.to_string(), v.to_string())).collect(),
        rows: vec![row(variant)],
    };
    let columns = ["a".to_string()];
    let three = case(vec![("a", "1"), ("b", "2"), ("c", "3")], "v");
    assert_eq!(cases_csv(&columns, &[three]).unwrap_err().field, "all[0].values");
    let renamed = case(vec![("z", "1")], "v");
    assert_eq!(cases_csv(&columns, &[renamed]).unwrap_err().field, "all[0].values");
    // A name a spreadsheet reads as a formula is guarded; a negative number stays a number.
    let csv = cases_csv(&columns, &[case(vec![("a", "-0.5")], "=1+1")]).unwrap();
    let line = csv.lines().nth(1).unwrap();
    assert!(line.starts_with("0,1,-0.5,\"'=1+1\","), "{line}");
    let header = csv.lines().next().unwrap().split(',').count();
    assert!(csv.lines().all(|l| l.split(',').count() == header), "{csv}");
}

fn info(features: RunFeatures) -> RunInfo {
    RunInfo {
        scene: "hostile".into(),
        figure: FigureKind::Tracking,
        joint_names: (0..4).map(|i| format!("j{i}")).collect(),
        features,
        samples: 10,
        replay: None,
    }
}

#[test]
fn a_level_count_no_controller_has_is_refused_not_looped_over() {
    // levels = usize::MAX hung csv_row_values (still running after 30 s) and made CsvWriter::new
    // panic with a capacity overflow.
    for levels in [1, 9, usize::MAX] {
        let f = RunFeatures {
            levels,
            ..Default::default()
        };
        let e = csv_row_values(&f, 4, &passive_impedance::Sample::zeros(4)).unwrap_err();
        assert_eq!(e.field, "levels", "{levels}: {e}");
        let names: Vec<String> = (0..4).map(|i| format!("j{i}")).collect();
        let e = CsvWriter::new(Vec::new(), &f, &names).err().expect("refused");
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput, "{levels}: {e}");
    }
    for levels in [0, 3, 8] {
        let f = RunFeatures {
            levels,
            ..Default::default()
        };
        assert!(f.check().is_ok(), "{levels}");
    }
}

#[test]
fn an_end_without_a_begun_variant_is_refused() {
    // end_variant before begin_variant (or twice) returned Ok, and summary.json listed a variant
    // without its CSV.
    let tmp = tempfile::tempdir().unwrap();
    let mut w = OutputWriter::new(info(RunFeatures::default()), tmp.path()).unwrap();
    let ghost = SummaryBuilder::new("ghost", "g", false, 0.0).finish(0, 0.0, 0);
    assert!(w.end_variant(&ghost).is_err(), "an end before any begin");
    let v = passive_impedance::VariantInfo {
        name: "a".into(),
        label: "a".into(),
    };
    w.begin_variant(&v).unwrap();
    w.sample(&passive_impedance::Sample::zeros(4)).unwrap();
    let a = SummaryBuilder::new("a", "a", false, 0.0).finish(1, 0.0, 0);
    w.end_variant(&a).unwrap();
    assert!(w.end_variant(&a).is_err(), "a second end of the same variant");
    let dir = w.finish(None).unwrap();
    let json = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(!json.contains("ghost"), "{json}");
}

#[cfg(feature = "rapier")]
fn hand(name: &str, path: Vec<PoseWaypoint>) -> Human {
    Human {
        name: name.into(),
        region: BodyRegion {
            mass: 0.6,
            stiffness: 75_000.0,
            max_force: 280.0,
            max_energy: None,
        },
        shape: ObstacleShape::Ball { radius: 0.04 },
        path,
        tether: Tether::default(),
    }
}

#[cfg(feature = "rapier")]
fn at(t: f64, position: [f64; 3]) -> PoseWaypoint {
    PoseWaypoint {
        t,
        position,
        rpy: [0.0; 3],
    }
}

#[cfg(feature = "rapier")]
#[test]
fn a_person_moves_no_faster_than_a_target_and_is_named_once() {
    // A path from 2 m to −998 m in 1 ms (10⁶ m/s) was accepted; streamed targets are held to
    // MAX_TARGET_SPEED.
    let fast = hand("h", vec![at(0.0, [2.0, 2.0, 0.0]), at(1e-3, [-998.0, 2.0, 0.0])]);
    let e = fast.validate().unwrap_err();
    assert_eq!(e.field, "path[1]", "{e}");
    let walking = hand("h", vec![at(0.0, [2.0, 2.0, 0.0]), at(1.0, [2.5, 2.0, 0.0])]);
    walking.validate().unwrap();
    // Two people of the same name could not be told apart in the records.
    let mut sim = passive_impedance::RapierSim::new(Vector3::zeros(), passive_impedance::Timing { dt: 1e-3, substeps: 1 }, 4).unwrap();
    sim.add_human(walking.clone()).unwrap();
    let e = sim.add_human(hand("h", vec![at(0.0, [-2.0, 2.0, 0.0])])).unwrap_err();
    assert_eq!(e.field, "name", "{e}");
    assert_eq!(sim.humans().len(), 1);
    sim.add_human(hand("other", vec![at(0.0, [-2.0, 2.0, 0.0])])).unwrap();
}

#[cfg(feature = "rapier")]
#[test]
fn a_push_train_draws_no_push_shorter_than_a_push_may_be() {
    // duration (1e-300, 1e-300) was accepted, and every push it drew was then refused.
    let scene = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push_train.ron")).unwrap();
    let mut train: passive_impedance::PushTrain = scene.scene.engine.world().unwrap().random_pushes.clone().unwrap();
    train.duration = (1e-300, 1e-300);
    assert_eq!(train.validate().unwrap_err().field, "duration");
    train.duration = (1e-6, 1e-3);
    train.validate().unwrap();
}

#[test]
fn a_csv_header_refuses_joint_names_that_would_break_it() {
    // Names with a comma and a line break gave a header of 4 lines (34 fields against 43).
    for bad in ["a,b", "c\nd", "\"q\"", ""] {
        let names = vec!["j0".to_string(), bad.to_string()];
        let e = CsvWriter::new(Vec::new(), &RunFeatures::default(), &names).err().expect("refused");
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput, "{bad:?}: {e}");
    }
}

#[test]
fn an_empty_piecewise_profile_is_refused_naming_its_samples() {
    // It validated as the zero profile: a schedule that says nothing was accepted as one that
    // says "no variation" (which is `Profile::Zero`).
    let empty = Profile::PiecewiseLinear { samples: vec![] };
    let e = empty.validate().unwrap_err();
    assert_eq!(e.field, "samples", "{e}");
    let mut p = ControllerParams {
        primary: PrimaryTask {
            coordinates: vec![Coordinate::X, Coordinate::Y],
            target: vec![0.6, 0.7],
            ..Default::default()
        },
        ..Default::default()
    };
    let q0 = [2.36, -1.57, -0.79, -0.79];
    p.null_space.target = q0.to_vec();
    let model = std::sync::Arc::new(RobotModel::planar_4r());
    Controller::new(model.clone(), p.clone(), &q0).expect("the same parameters with a zero profile");
    p.null_space.stiffness.variable = empty;
    let e = Controller::new(model, p, &q0).unwrap_err();
    assert!(e.to_string().contains("samples"), "{e}");
    // One sample is a constant profile, still accepted.
    assert!(Profile::PiecewiseLinear { samples: vec![(0.0, 2.0)] }.validate().is_ok());
}

#[test]
fn a_recorder_ends_the_variant_begun_last_once() {
    // A second end overwrote the summary silently (the output writer refuses it).
    let mut r = Recorder::new(info(RunFeatures::default()));
    let s = SummaryBuilder::new("a", "a", false, 0.0).finish(0, 0.0, 0);
    assert!(r.end_variant(&s).is_err(), "an end before any begin");
    let v = passive_impedance::VariantInfo {
        name: "a".into(),
        label: "a".into(),
    };
    r.begin_variant(&v).unwrap();
    r.end_variant(&s).unwrap();
    assert!(r.end_variant(&s).is_err(), "a second end");
    assert!(r.sample(&passive_impedance::Sample::zeros(4)).is_err(), "a sample after the end");
}

#[test]
fn a_csv_header_refuses_a_joint_name_twice() {
    let names = vec!["j0".to_string(), "j0".to_string()];
    let e = CsvWriter::new(Vec::new(), &RunFeatures::default(), &names).err().expect("refused");
    assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput, "{e}");
}

/// Runs `f` on a thread; `None` if it did not finish within `secs` (a hang).
#[cfg(all(feature = "sweep", feature = "rapier"))]
fn within<T: Send + 'static>(secs: u64, f: impl FnOnce() -> T + Send + 'static) -> Option<T> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(std::time::Duration::from_secs(secs)).ok()
}

#[cfg(all(feature = "sweep", feature = "rapier"))]
#[test]
fn crafted_case_files_are_run_again_not_trusted_and_never_hang_the_figure() {
    // A case file whose value was "inf", or whose tank minimum was f64::MAX, made the figure's
    // axis reach infinity and the resumed run spin for good; a case without rows counted as
    // complete (skipped forever, missing from cases.csv); a link to a file elsewhere was read.
    type Edit = fn(&mut serde_json::Value);
    let edits: [(&str, Edit); 5] = [
        ("value inf", |v| v["values"][0][1] = "inf".into()),
        ("value NaN", |v| v["values"][0][1] = "NaN".into()),
        ("no rows", |v| v["rows"] = serde_json::json!([])),
        ("negative wall time", |v| v["rows"][0]["wall_seconds"] = (-1.0).into()),
        ("tank minimum f64::MAX", |v| v["rows"][0]["tank_min"] = f64::MAX.into()),
    ];
    for (what, edit) in edits {
        let tmp = tempfile::tempdir().unwrap();
        let body = "samples: 2, seed: 3, variants: [\"refill\"], vary: [Uniform(param: Kappa, low: 0.1, high: 0.9)], duration: 0.02";
        let c = Campaign::load(sweep_file(tmp.path(), "crafted", &["push_train.ron"], body)).unwrap();
        let out = tmp.path().join("out");
        let first = passive_impedance::run_sweep(&c, &out, 1, (0, 1), &|_| {}).unwrap();
        let case0 = first.dir.join("cases").join("0000000.json");
        let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&case0).unwrap()).unwrap();
        edit(&mut v);
        std::fs::write(&case0, serde_json::to_string(&v).unwrap()).unwrap();
        let report = within(120, move || {
            passive_impedance::run_sweep(&c, &out, 1, (0, 1), &|_| {}).map(|r| (r.ran, r.present))
        })
        .unwrap_or_else(|| panic!("{what}: the resumed run did not finish in 120 s"));
        let (ran, present) = report.unwrap();
        if what == "tank minimum f64::MAX" {
            // A finite number: kept, and the figure leaves it out instead of spinning.
            assert_eq!((ran, present), (0, 2), "{what}");
        } else {
            assert_eq!((ran, present), (1, 2), "{what}: the crafted case is run again");
        }
    }
    // A case file that is a link to one elsewhere is not the folder's own.
    #[cfg(unix)]
    {
        let tmp = tempfile::tempdir().unwrap();
        let c = Campaign::load(sweep_file(
            tmp.path(),
            "linked",
            &["push_train.ron"],
            "samples: 2, seed: 3, vary: [PushSeed], duration: 0.02",
        ))
        .unwrap();
        let out = tmp.path().join("out");
        let first = passive_impedance::run_sweep(&c, &out, 1, (0, 1), &|_| {}).unwrap();
        let case0 = first.dir.join("cases").join("0000000.json");
        let elsewhere = tmp.path().join("elsewhere.json");
        std::fs::rename(&case0, &elsewhere).unwrap();
        std::os::unix::fs::symlink(&elsewhere, &case0).unwrap();
        let again = passive_impedance::run_sweep(&c, &out, 1, (0, 1), &|_| {}).unwrap();
        assert_eq!(again.ran, 1, "the linked case is run again");
    }
}

#[cfg(all(feature = "sweep", feature = "rapier"))]
#[test]
fn two_paths_to_one_base_scene_are_refused() {
    // "push_train.ron" and "../scenes/push_train.ron" named the same scene twice in the scene
    // column.
    let tmp = tempfile::tempdir().unwrap();
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let text = format!(
        "Sweep(name: \"twice\", scenes: [{:?}, {:?}], samples: 1, seed: 1, vary: [PushSeed], duration: 0.02)",
        scenes.join("push_train.ron"),
        scenes.join("..").join("scenes").join("push_train.ron")
    );
    let path = tmp.path().join("twice.ron");
    std::fs::write(&path, text).unwrap();
    assert_eq!(refused_field(&path), "scenes[1]");
}

#[cfg(all(unix, feature = "rapier"))]
#[test]
fn a_linked_marker_does_not_make_a_users_folder_an_earlier_run() {
    // A folder with a link named like the marker was replaced, and the user's files in it lost.
    let tmp = tempfile::tempdir().unwrap();
    let scene = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push.ron")).unwrap();
    let mut short = scene.clone();
    short.steps = 5;
    let out = tmp.path().join("out");
    // A real run's folder elsewhere, whose marker the link points to.
    passive_impedance::run_scene_to_folder(&short, &tmp.path().join("real"), false).unwrap();
    let mine = out.join(&short.scene.name);
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::write(mine.join("thesis.tex"), "mine").unwrap();
    let real_marker = tmp.path().join("real").join(&short.scene.name).join(passive_impedance::MARKER);
    std::os::unix::fs::symlink(real_marker, mine.join(passive_impedance::MARKER)).unwrap();
    assert!(passive_impedance::run_scene_to_folder(&short, &out, false).is_err());
    assert_eq!(std::fs::read_to_string(mine.join("thesis.tex")).unwrap(), "mine");
}

#[cfg(all(feature = "sweep", feature = "rapier"))]
#[test]
fn a_base_scene_named_like_a_number_keeps_its_cases() {
    // The scene column holds a name: a scene named "inf" is a valid name, and its cases must be
    // read back as complete (not run again on every resume).
    let tmp = tempfile::tempdir().unwrap();
    let src = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push_train.ron")).unwrap();
    let named = src.replacen("name: \"push_train\"", "name: \"inf\"", 1);
    assert_ne!(named, src);
    std::fs::write(tmp.path().join("inf.ron"), named).unwrap();
    std::fs::write(tmp.path().join("push_train.ron"), src).unwrap();
    let sweep = tmp.path().join("two.ron");
    std::fs::write(
        &sweep,
        "Sweep(name: \"two\", scenes: [\"inf.ron\", \"push_train.ron\"], samples: 1, seed: 1, vary: [PushSeed], duration: 0.02)",
    )
    .unwrap();
    let c = Campaign::load(&sweep).unwrap();
    let out = tmp.path().join("out");
    let first = passive_impedance::run_sweep(&c, &out, 1, (0, 1), &|_| {}).unwrap();
    assert_eq!((first.ran, first.present), (2, 2));
    let again = passive_impedance::run_sweep(&c, &out, 1, (0, 1), &|_| {}).unwrap();
    assert_eq!((again.ran, again.present), (0, 2), "both cases are complete");
}

#[cfg(feature = "rapier")]
#[test]
fn the_forces_held_on_an_arm_are_bounded_in_number() {
    // 200 000 forces of 1e5 N each were accepted (each valid alone) and made the plant unstable.
    let scene = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push.ron")).unwrap();
    let mut sim = passive_impedance::rapier_sim(&scene, &scene.variants[0].params).unwrap();
    let hand = HandForce {
        body: 3,
        point: Vector3::new(0.1, 0.0, 0.0),
        force: Vector3::new(0.0, 1.0, 0.0),
    };
    let max = passive_impedance::limits::MAX_HAND_FORCES;
    let e = sim.set_hand_forces(0, vec![hand.clone(); max + 1]).unwrap_err();
    assert_eq!(e.field, "hands", "{e}");
    sim.set_hand_forces(0, vec![hand; max]).unwrap();
}
