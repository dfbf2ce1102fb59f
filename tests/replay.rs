//! replay.html: self-contained (no network, no external script, style or font), small
//! (decimated to the display rate), and working in a real browser — headless Chromium loads the
//! page with `#selftest`, which draws a frame, moves the slider to the end and reports whether
//! the drawing changed and whether any script error occurred. Skipped, with the reason printed,
//! where Chromium is not installed (`apt-get install chromium-headless-shell`).

mod common;
use common::hostile::Tree;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A short contact scene (an obstacle, contact and push forces) run into a fresh tree.
fn replay_of(scene: &str, seconds: f64) -> (Tree, PathBuf) {
    replay_of_text(scene, &common::hostile::shipped(scene), seconds)
}

fn replay_of_text(scene: &str, text: &str, seconds: f64) -> (Tree, PathBuf) {
    let tree = Tree::new();
    let at = text.find("\n    duration: ").expect("a scene duration") + 1;
    let end = at + text[at..].find('\n').unwrap();
    let text = format!("{}    duration: {seconds:?},{}", &text[..at], &text[end..]);
    let o = tree.run(text.as_bytes(), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let name = scene.trim_end_matches(".ron");
    let page = tree.out().join(name).join("replay.html");
    assert!(page.is_file());
    (tree, page)
}

#[test]
fn the_replay_is_self_contained_and_small() {
    let (_tree, page) = replay_of("contact_wall.ron", 6.0);
    let html = std::fs::read_to_string(&page).unwrap();
    for external in ["http://", "https://", "<script src", "<link", "@import", "url("] {
        assert!(!html.contains(external), "the page refers to something outside it: {external}");
    }
    let kib = html.len() / 1024;
    eprintln!("replay.html of a 6 s run, 2 variants: {kib} KiB");
    assert!(kib < 1024, "{kib} KiB");
    // 30 frames per second of the 6 s run, per variant.
    let data = &html[html.find("type=\"application/json\">").unwrap() + 24..];
    let json: serde_json::Value = serde_json::from_str(&data[..data.find("</script>").unwrap()]).unwrap();
    let tracks = json["tracks"].as_array().unwrap();
    assert_eq!(tracks.len(), 2);
    let frames = tracks[0]["t"].as_array().unwrap().len();
    assert!((170..=190).contains(&frames), "{frames} frames");
    // The chain is the model's forward kinematics: the last point is the end effector, 4 × 0.5 m
    // of links from the base at most.
    let chain = tracks[0]["chain"][0].as_array().unwrap();
    assert_eq!(chain.len(), 3 * 6, "base, four joints, the tip");
    let tip = [chain[15].as_f64().unwrap(), chain[16].as_f64().unwrap()];
    assert!((tip[0] - 0.8536).abs() < 1e-3 && (tip[1] - 0.3536).abs() < 1e-3, "{tip:?}");
    assert_eq!(json["obstacles"][0]["kind"], "box");
}

fn chromium() -> Option<PathBuf> {
    ["chromium-headless-shell", "chromium", "chromium-browser"]
        .iter()
        .flat_map(|b| {
            std::env::var_os("PATH")
                .map(|p| std::env::split_paths(&p).map(move |d| d.join(b)).collect::<Vec<_>>())
                .unwrap_or_default()
        })
        .find(|p| p.is_file())
}

fn self_test(browser: &Path, page: &Path) -> serde_json::Value {
    let url = format!("file://{}#selftest", page.canonicalize().unwrap().display());
    let o = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=2000",
            "--dump-dom",
        ])
        .arg(&url)
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&o.stdout);
    let at = dom
        .find("<pre id=\"selftest\">")
        .unwrap_or_else(|| panic!("no self-test in the page: {}", String::from_utf8_lossy(&o.stderr)))
        + 19;
    let report = &dom[at..at + dom[at..].find("</pre>").unwrap()];
    serde_json::from_str(&report.replace("&quot;", "\"").replace("&amp;", "&")).unwrap_or_else(|e| panic!("{e}: {report}"))
}

#[test]
fn the_replay_runs_in_a_real_browser() {
    let Some(browser) = chromium() else {
        eprintln!("skipped: no headless Chromium (apt-get install chromium-headless-shell)");
        return;
    };
    for scene in ["contact_wall.ron", "panda_push.ron", "panda_three_levels_push.ron"] {
        let (_tree, page) = replay_of(scene, 1.0);
        let report = self_test(&browser, &page);
        eprintln!("{scene}: {report}");
        assert_eq!(report["ok"], true, "{scene}: {report}");
        assert_eq!(report["errors"].as_array().unwrap().len(), 0);
    }
    // Labels are text, never markup: these would end or comment out the page's script.
    let text = common::hostile::shipped("contact_wall.ron")
        .replace("label: \"tank off\"", "label: \"<!--<script>\"")
        .replace(
            "label: \"tank on (2 J, no refill)\"",
            "label: \"</script><script>throw 1</script>\"",
        );
    assert!(text.contains("<!--<script>") && text.contains("throw 1"));
    let (_tree, page) = replay_of_text("contact_wall.ron", &text, 0.5);
    let report = self_test(&browser, &page);
    assert_eq!(report["ok"], true, "hostile labels: {report}");
    assert_eq!(report["errors"].as_array().unwrap().len(), 0);
}
