//! The numbers of the shipped scenes are a contract: every column that a shipped scene's CSV
//! had when `tests/fixtures/shipped_scene_columns.json` was recorded must still hold exactly
//! the same values (FNV-1a of the column's text, row by row). New columns may be added; a
//! changed number fails here and must be explained in the commit that re-records the fixture.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h = 0xcbf29ce484222325u64;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

#[test]
fn shipped_scenes_keep_every_recorded_column_bit_identical() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let fixture: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("tests/fixtures/shipped_scene_columns.json")).unwrap()).unwrap();
    let out = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (scene, variants) in fixture.as_object().unwrap() {
        let o = Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
            .arg("run")
            .arg(root.join("scenes").join(format!("{scene}.ron")))
            .arg("--out")
            .arg(out.path())
            .output()
            .unwrap();
        assert!(o.status.success(), "{scene}: {}", String::from_utf8_lossy(&o.stderr));
        for (variant, want) in variants.as_object().unwrap() {
            let text = std::fs::read_to_string(out.path().join(scene).join(format!("{variant}.csv"))).unwrap();
            let mut lines = text.lines();
            let header: Vec<&str> = lines.next().unwrap().split(',').collect();
            let mut columns: BTreeMap<&str, Vec<u8>> = BTreeMap::new();
            let mut rows = 0;
            for line in lines {
                rows += 1;
                for (name, value) in header.iter().zip(line.split(',')) {
                    let c = columns.entry(name).or_default();
                    c.extend_from_slice(value.as_bytes());
                    c.push(b'\n');
                }
            }
            assert_eq!(rows as u64, want["rows"].as_u64().unwrap(), "{scene}/{variant}: row count");
            for (name, hash) in want["columns"].as_object().unwrap() {
                match columns.get(name.as_str()) {
                    None => failures.push(format!("{scene}/{variant}: column {name} is gone")),
                    Some(c) if format!("{:016x}", fnv1a(c)) != hash.as_str().unwrap() => {
                        failures.push(format!("{scene}/{variant}: column {name} changed"))
                    }
                    _ => {}
                }
            }
        }
    }
    assert!(failures.is_empty(), "{} differences:\n{}", failures.len(), failures.join("\n"));
}
