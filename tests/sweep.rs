//! Campaigns: every case determined by the sweep and its index — the same rows with 1 and 2
//! threads, four shards merged equal the unsharded run, a rerun after losing half the case
//! files redoes exactly those, `--case K` reproduces its row — and bad sweep files refused.

use passive_impedance::{Campaign, merge_sweeps as merge, run_sweep as run};
use std::path::{Path, PathBuf};
use std::process::Command;

fn sweep_file(dir: &Path, samples: usize) -> PathBuf {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push_train.ron");
    let text = format!(
        "Sweep(\n    name: \"small\",\n    scenes: [{scene:?}],\n    samples: {samples},\n    seed: 11,\n    variants: [\"refill\", \"tank_off\"],\n    vary: [PushSeed, Uniform(param: PrimaryStiffnessAmplitude, low: 10.0, high: 60.0), Grid(param: Kappa, values: [0.3, 0.8])],\n    duration: 0.4,\n)\n"
    );
    let path = dir.join("small.ron");
    std::fs::write(&path, text).unwrap();
    path
}

/// cases.csv without its wall-time column (the one number that differs from run to run).
fn rows(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("cases.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let wall = header.iter().position(|h| h.contains("wall")).expect("a wall-time column");
    assert!(
        ["made", "engine", "controller"]
            .iter()
            .all(|k| header.iter().any(|h| h.contains(k)))
    );
    lines
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| *i != wall)
                .map(|(_, c)| c)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}

#[test]
fn threads_shards_and_reruns_give_the_same_rows() {
    let tmp = tempfile::tempdir().unwrap();
    let campaign = Campaign::load(sweep_file(tmp.path(), 4)).unwrap();
    assert_eq!(campaign.len(), 8);
    let none = |_| {};
    let one = run(&campaign, &tmp.path().join("one"), 1, (0, 1), &none).unwrap();
    let two = run(&campaign, &tmp.path().join("two"), 2, (0, 1), &none).unwrap();
    assert_eq!((one.ran, two.ran, one.present), (8, 8, 8));
    let reference = rows(&one.dir);
    assert_eq!(reference.len(), 8 * 2);
    assert_eq!(rows(&two.dir), reference, "1 and 2 threads");
    // Four shards, each in its own folder, merged.
    let shards: Vec<PathBuf> = (0..4)
        .map(|i| run(&campaign, &tmp.path().join(format!("shard{i}")), 1, (i, 4), &none).unwrap().dir)
        .collect();
    assert!(shards.iter().all(|d| rows(d).len() == 2 * 2));
    let merged = merge(&shards, &tmp.path().join("merged")).unwrap();
    assert_eq!(rows(&merged.dir), reference, "four shards merged");
    // Half the case files lost: the rerun redoes exactly those.
    let cases = one.dir.join("cases");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&cases).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    for f in files.iter().step_by(2) {
        std::fs::remove_file(f).unwrap();
    }
    let rerun = run(&campaign, &tmp.path().join("one"), 2, (0, 1), &none).unwrap();
    assert_eq!((rerun.ran, rerun.skipped), (4, 4));
    assert_eq!(rows(&rerun.dir), reference, "the rerun");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(one.dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["complete"], 8);
    assert!(
        summary["variants"][0]["worst_by_made_total"][0]["rerun"]
            .as_str()
            .unwrap()
            .contains("--case")
    );
}

#[test]
fn rerunning_one_case_reproduces_its_row_and_writes_its_logs() {
    let tmp = tempfile::tempdir().unwrap();
    let file = sweep_file(tmp.path(), 2);
    let campaign = Campaign::load(&file).unwrap();
    let all = run(&campaign, &tmp.path().join("out"), 2, (0, 1), &|_| {}).unwrap();
    let reference = rows(&all.dir);
    let (result, dir) = passive_impedance::run_sweep_case(&campaign, 3, &tmp.path().join("case")).unwrap();
    let csv = passive_impedance::cases_csv(&campaign.columns(), std::slice::from_ref(&result)).unwrap();
    let mine: Vec<String> = csv.lines().skip(1).map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect();
    let theirs: Vec<String> = reference.iter().filter(|r| r.starts_with("3,")).cloned().collect();
    assert_eq!(mine, theirs);
    let dir = dir.unwrap();
    for f in ["refill.csv", "tank_off.csv", "summary.json"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    // The command line does the same, and refuses a case out of range with one line.
    let bin = env!("CARGO_BIN_EXE_passive-impedance");
    let o = Command::new(bin)
        .arg("sweep")
        .arg(&file)
        .args(["--case", "3", "--out"])
        .arg(tmp.path().join("cli"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(bin)
        .arg("sweep")
        .arg(&file)
        .args(["--case", "99", "--out"])
        .arg(tmp.path().join("cli"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!((o.status.code(), err.lines().count()), (Some(1), 1), "{err}");
    assert!(err.contains("case 99"), "{err}");
}

#[test]
fn bad_sweeps_and_foreign_folders_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(sweep_file(tmp.path(), 2)).unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_experiment_1.ron");
    for (what, text, field) in [
        ("unknown field", good.replace("seed: 11,", "seed: 11, speed: 2,"), ""),
        ("no cases", good.replace("samples: 2,", "samples: 0,"), "samples"),
        ("empty grid", good.replace("values: [0.3, 0.8]", "values: []"), "vary[2].values"),
        (
            "low above high",
            good.replace("low: 10.0, high: 60.0", "low: 70.0, high: 60.0"),
            "vary[1].high",
        ),
        ("bad name", good.replace("name: \"small\"", "name: \"../up\""), "name"),
        (
            "no push train",
            good.replace(
                &format!("{:?}", Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push_train.ron")),
                &format!("{scene:?}"),
            ),
            "vary[0]",
        ),
        (
            "unknown field in a vary entry",
            good.replace("high: 60.0)", "high: 60.0, extra: 1)"),
            "vary[1]",
        ),
        (
            "a misspelt pose range",
            good.replace(
                "Grid(param: Kappa, values: [0.3, 0.8])",
                "ObstaclePose(obstacle: 0, position: ((1.0, 1.1), (0.0, 0.1), (0.0, 0.0)), rpyy: ((0.0, 0.0), (0.0, 0.0), (-0.2, 0.2)))",
            ),
            "vary[2]",
        ),
        (
            "a name too long for its cases' folders",
            good.replace("name: \"small\"", &format!("name: \"{}\"", "s".repeat(53))),
            "name",
        ),
        (
            "a duration no case can run",
            good.replace("duration: 0.4,", "duration: 1e6,"),
            "duration",
        ),
        (
            "no such variant",
            good.replace("variants: [\"refill\", \"tank_off\"]", "variants: [\"nope\"]"),
            "variants[0]",
        ),
    ] {
        let path = tmp.path().join("bad.ron");
        std::fs::write(&path, &text).unwrap();
        let e = Campaign::load(&path).unwrap_err();
        assert!(e.field.starts_with(field), "{what}: {e}");
        assert!(!e.to_string().contains('\n'), "{what}: {e}");
    }
    // A folder of another sweep is not mixed in; one not written by this crate is not touched.
    let a = Campaign::load(sweep_file(tmp.path(), 1)).unwrap();
    run(&a, &tmp.path().join("out"), 1, (0, 1), &|_| {}).unwrap();
    let b = Campaign::load(sweep_file(tmp.path(), 3)).unwrap();
    let e = run(&b, &tmp.path().join("out"), 1, (0, 1), &|_| {}).unwrap_err();
    assert!(e.reason.contains("another sweep"), "{e}");
    std::fs::create_dir_all(tmp.path().join("mine/small")).unwrap();
    std::fs::write(tmp.path().join("mine/small/notes.txt"), "keep").unwrap();
    assert!(run(&a, &tmp.path().join("mine"), 1, (0, 1), &|_| {}).is_err());
    assert_eq!(std::fs::read_to_string(tmp.path().join("mine/small/notes.txt")).unwrap(), "keep");
}

/// The shipped campaigns' first cases: with the tank on, the controller's part of the energy
/// made is at most 1e-6 J in every case; with it off, the arm is made to gain energy. (All the
/// cases: `cargo test --release --test sweep -- --ignored`, about 2 minutes on one thread.)
fn campaign_check(file: &str, cases: std::ops::Range<usize>) {
    let campaign = Campaign::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps").join(file)).unwrap();
    let mut off_making = 0;
    let n = cases.len();
    for k in cases {
        let result = campaign.run_case(&campaign.case(k).unwrap());
        for r in &result.rows {
            assert!(r.fault.is_empty(), "{file} case {k} {}: {}", r.variant, r.fault);
            let made = r.made_controller.unwrap();
            if r.variant.contains("off") {
                off_making += (made > 1e-3) as usize;
            } else {
                assert!(made <= 1e-6, "{file} case {k} {}: the controller made {made:e} J", r.variant);
            }
        }
    }
    assert!(
        off_making * 10 >= n * 9,
        "{file}: only {off_making} of {n} tank-off cases made energy"
    );
}

#[test]
fn the_shipped_campaigns_first_cases_are_passive_with_the_tank() {
    campaign_check("push_campaign.ron", 0..12);
    campaign_check("contact_campaign.ron", 0..6);
}

#[test]
#[ignore = "the whole campaigns, one thread: about 2 minutes in release"]
fn the_whole_push_campaign_is_passive_with_the_tank() {
    campaign_check("push_campaign.ron", 0..1000);
    campaign_check("contact_campaign.ron", 0..200);
}

/// Folders are input too: a merge never writes another sweep's folder, never trusts a forged
/// `sweep.json` (its name is a path, its count a loop), a run never replaces a campaign folder
/// nor a campaign a run's; a changed URDF is a changed sweep; bad arguments are one line.
#[test]
fn foreign_and_forged_folders_and_bad_arguments_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let none = |_| {};
    let a = Campaign::load(sweep_file(t, 1)).unwrap();
    let a_dir = run(&a, &t.join("out"), 1, (0, 1), &none).unwrap().dir;
    let before = std::fs::read_to_string(a_dir.join("cases.csv")).unwrap();
    // The same name, another sweep: its shard is not merged into `out`.
    let b = Campaign::load(sweep_file(t, 3)).unwrap();
    let b_dir = run(&b, &t.join("b"), 1, (0, 1), &none).unwrap().dir;
    let e = merge(std::slice::from_ref(&b_dir), &t.join("out")).unwrap_err();
    assert!(e.reason.contains("another sweep"), "{e}");
    assert_eq!(std::fs::read_to_string(a_dir.join("cases.csv")).unwrap(), before);
    // A forged sweep.json: a name that is a path, an endless count.
    let identity = std::fs::read_to_string(a_dir.join("sweep.json")).unwrap();
    for (what, forged) in [
        (
            "a path as name",
            identity.replace("\"name\": \"small\"", "\"name\": \"../../escaped\""),
        ),
        (
            "an absolute name",
            identity.replace("\"name\": \"small\"", &format!("\"name\": {:?}", t.join("abs"))),
        ),
        (
            "an endless count",
            identity.replace("\"cases\": 2", "\"cases\": 18446744073709551615"),
        ),
    ] {
        assert_ne!(forged, identity, "{what}");
        std::fs::write(a_dir.join("sweep.json"), &forged).unwrap();
        let e = merge(std::slice::from_ref(&a_dir), &t.join("m/deep")).unwrap_err();
        assert!(e.reason.contains("not a campaign folder"), "{what}: {e}");
        assert!(
            !t.join("escaped").exists() && !t.join("abs").exists() && !t.join("m/deep").exists(),
            "{what}"
        );
    }
    std::fs::write(a_dir.join("sweep.json"), &identity).unwrap();
    // Links inside a campaign folder are not followed: `cases/` is refused, the figure replaced.
    #[cfg(unix)]
    {
        let linked = t.join("linked/small");
        std::fs::create_dir_all(&linked).unwrap();
        std::fs::create_dir_all(t.join("elsewhere")).unwrap();
        for f in ["sweep.json", passive_impedance::CAMPAIGN_MARKER] {
            std::fs::copy(a_dir.join(f), linked.join(f)).unwrap();
        }
        std::os::unix::fs::symlink(t.join("elsewhere"), linked.join("cases")).unwrap();
        let e = merge(std::slice::from_ref(&a_dir), &t.join("linked")).unwrap_err();
        assert!(e.reason.contains("link"), "{e}");
        assert!(run(&a, &t.join("linked"), 1, (0, 1), &none).is_err());
        assert_eq!(std::fs::read_dir(t.join("elsewhere")).unwrap().count(), 0);
        std::fs::write(t.join("victim"), "precious").unwrap();
        std::fs::remove_file(a_dir.join("small.png")).ok();
        std::os::unix::fs::symlink(t.join("victim"), a_dir.join("small.png")).unwrap();
        run(&a, &t.join("out"), 1, (0, 1), &none).unwrap();
        assert_eq!(std::fs::read_to_string(t.join("victim")).unwrap(), "precious");
    }
    // A run never replaces a campaign folder, and a campaign never resumes into a run's.
    let e = passive_impedance::Staging::new(&t.join("out"), "small").err().unwrap();
    assert!(e.reason.contains("campaign"), "{e}");
    let run_dir = passive_impedance::Staging::new(&t.join("runs"), "small").unwrap().commit().unwrap();
    let e = run(&a, &t.join("runs"), 1, (0, 1), &none).unwrap_err();
    assert!(e.reason.contains("a run's outputs"), "{e}");
    assert!(run_dir.join(passive_impedance::MARKER).is_file());
    // An empty shard still names the varied columns.
    let empty = run(&a, &t.join("empty"), 1, (5, 8), &none).unwrap();
    assert_eq!(empty.shard_cases, 0);
    let header = std::fs::read_to_string(empty.dir.join("cases.csv")).unwrap();
    assert!(
        header.starts_with("case,seed,push_seed,primary_stiffness_amplitude,kappa,variant,"),
        "{header}"
    );
    // A URDF changed on disk changes the sweep.
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::create_dir_all(t.join("robots")).unwrap();
    std::fs::create_dir_all(t.join("scenes")).unwrap();
    let urdf = std::fs::read_to_string(manifest.join("robots/panda_arm.urdf")).unwrap();
    std::fs::write(t.join("robots/panda_arm.urdf"), &urdf).unwrap();
    std::fs::copy(manifest.join("scenes/panda_push.ron"), t.join("scenes/panda_push.ron")).unwrap();
    let panda = t.join("scenes/panda.ron");
    std::fs::write(
        &panda,
        "Sweep(name: \"panda\", scenes: [\"panda_push.ron\"], samples: 2, seed: 1, vary: [Uniform(param: Kappa, low: 0.1, high: 0.9)])",
    )
    .unwrap();
    let before = Campaign::load(&panda).unwrap().id().to_string();
    let link3 = urdf.find("<link name=\"panda_link3\"").unwrap();
    let at = link3 + urdf[link3..].find("<mass value=\"").unwrap() + 13;
    std::fs::write(t.join("robots/panda_arm.urdf"), format!("{}9{}", &urdf[..at], &urdf[at..])).unwrap();
    assert_ne!(Campaign::load(&panda).unwrap().id(), before, "the mass of a moving link changed");
    // Bad arguments: one line, exit 1.
    let file = sweep_file(t, 1);
    for args in [
        &["--jobs", "0"][..],
        &["--jobs", "100000"],
        &["--shard", "3/2"],
        &["--shard", "1/18446744073709551616"],
        &["--case", "1", "--jobs", "2"],
        &["--case", "-1"],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
            .arg("sweep")
            .arg(&file)
            .args(args)
            .arg("--out")
            .arg(t.join("cli"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!((o.status.code(), err.lines().count()), (Some(1), 1), "{args:?}: {err}");
        assert!(!t.join("cli").exists(), "{args:?}");
    }
}
