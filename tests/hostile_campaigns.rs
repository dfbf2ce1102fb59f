//! Hostile values from code through campaigns, the CSV and output sinks, people and push trains,
//! each with the contract it must keep: no panic, no file outside the output folder, a refusal
//! that names the field, nothing silently ignored. (Found by an adversarial review.)
#![cfg(all(feature = "sweep", feature = "rapier"))]

use passive_impedance::prelude::*;
use passive_impedance::{Campaign, CsvWriter, RapierSim, Timing};
use passive_impedance::{
    CaseResult, CaseRow, FigureKind, OutputWriter, PushTrain, RunFeatures, RunInfo, RunSink, SummaryBuilder, cases_csv, csv_row_values,
};
use std::path::{Path, PathBuf};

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

fn refused_field(path: &Path) -> String {
    match Campaign::load(path) {
        Ok(c) => panic!("accepted a sweep of {} cases", c.len()),
        Err(e) => e.field,
    }
}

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
        "samples: 1, seed: 1, vary: [Grid(param: Kappa, values: [0.2, 0.4]), Uniform(param: SMax, low: 2.0, high: 3.0)], duration: 0.02",
    );
    assert_eq!(Campaign::load(ok).unwrap().len(), 2);
}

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

fn at(t: f64, position: [f64; 3]) -> PoseWaypoint {
    PoseWaypoint {
        t,
        position,
        rpy: [0.0; 3],
    }
}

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
    let mut sim = RapierSim::new(Vector3::zeros(), Timing { dt: 1e-3, substeps: 1 }, 4).unwrap();
    sim.add_human(walking.clone()).unwrap();
    let e = sim.add_human(hand("h", vec![at(0.0, [-2.0, 2.0, 0.0])])).unwrap_err();
    assert_eq!(e.field, "name", "{e}");
    assert_eq!(sim.humans().len(), 1);
    sim.add_human(hand("other", vec![at(0.0, [-2.0, 2.0, 0.0])])).unwrap();
}

#[test]
fn a_push_train_draws_no_push_shorter_than_a_push_may_be() {
    // duration (1e-300, 1e-300) was accepted, and every push it drew was then refused.
    let scene = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push_train.ron")).unwrap();
    let mut train: PushTrain = scene.scene.engine.world().unwrap().random_pushes.clone().unwrap();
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
