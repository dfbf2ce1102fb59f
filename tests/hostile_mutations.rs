//! Mutated shipped scenes: tokens dropped, duplicated or swapped, numbers replaced by NaN,
//! ±inf, ±1e308, −0 or 1e-320, random characters (control characters included) inserted.
//! Loading never panics and every error is one line of visible text located as
//! `FILE:LINE:COLUMN: `; a mutant that still loads is run for a few periods, which never panics
//! either and fails only with one-line errors. 2000 cases in the normal run, 20,000 in the
//! ignored long run.

use passive_impedance::Scene;
use passive_impedance::simulate;
use proptest::prelude::*;
use std::path::{Path, PathBuf};

const SCENES: [&str; 8] = [
    "paper_experiment_1.ron",
    "paper_experiment_2.ron",
    "paper_experiment_1_rapier.ron",
    "paper_experiment_2_rapier.ron",
    "push.ron",
    "contact_wall.ron",
    "panda_push.ron",
    "panda_variable_stiffness.ron",
];

fn path_of(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name)
}

/// The tokens of RON text as byte ranges: identifiers, numbers, strings, comments, single
/// punctuation characters (whitespace is not a token).
fn tokens(s: &str) -> Vec<(usize, usize)> {
    let b = s.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let start = i;
        let c = b[i];
        if c.is_ascii_whitespace() {
            i += 1;
            continue;
        } else if c == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if c == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i = (i + 1).min(b.len());
        } else if c.is_ascii_alphanumeric() || c == b'_' || c == b'.' || c == b'-' {
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b"_.-+".contains(&b[i])) {
                i += 1;
            }
        } else {
            i += s[i..].chars().next().map_or(1, |ch| ch.len_utf8());
        }
        out.push((start, i));
    }
    out
}

fn is_number(t: &str) -> bool {
    t.trim_start_matches('-').starts_with(|c: char| c.is_ascii_digit())
}

const NUMBERS: [&str; 8] = ["NaN", "inf", "-inf", "1e308", "-1e308", "-0.0", "1e-320", "0"];

/// Applies mutation `op` at token `at` (modulo the token count).
fn mutate(text: &str, op: u8, at: usize, choice: usize, ch: char) -> String {
    let toks = tokens(text);
    let (a, b) = toks[at % toks.len()];
    match op % 6 {
        0 => format!("{}{}", &text[..a], &text[b..]),
        1 => format!("{}{}{}", &text[..b], &text[a..b], &text[b..]),
        2 => {
            // The n-th number token, replaced.
            let numbers: Vec<_> = toks.iter().filter(|(x, y)| is_number(&text[*x..*y])).collect();
            let &&(x, y) = numbers.get(at % numbers.len().max(1)).unwrap_or(&&(a, b));
            format!("{}{}{}", &text[..x], NUMBERS[choice % NUMBERS.len()], &text[y..])
        }
        3 => format!("{}{ch}{}", &text[..a], &text[a..]),
        4 => {
            let (c, d) = toks[(at / 7 + choice) % toks.len()];
            if c > b {
                format!("{}{}{}{}{}", &text[..a], &text[c..d], &text[b..c], &text[a..b], &text[d..])
            } else {
                text.to_string()
            }
        }
        _ => {
            // Truncate at a token.
            text[..a].to_string()
        }
    }
}

fn check_one_line(what: &str, e: &str) -> Result<(), TestCaseError> {
    prop_assert!(
        !e.contains('\n') && !e.chars().any(|c| c.is_control()),
        "{what}: not one visible line: {e:?}"
    );
    Ok(())
}

fn check(scene: usize, op: u8, at: usize, choice: usize, ch: char) -> Result<(), TestCaseError> {
    let name = SCENES[scene % SCENES.len()];
    let path = path_of(name);
    let text = std::fs::read_to_string(&path).unwrap();
    let mutant = mutate(&text, op, at, choice, ch);
    let loaded = std::panic::catch_unwind(|| Scene::load_str(&mutant, &path));
    let loaded = match loaded {
        Err(_) => return Err(TestCaseError::fail(format!("{name}: loading panicked on:\n{mutant}"))),
        Ok(Err(e)) => {
            let e = e.to_string();
            check_one_line(name, &e)?;
            let prefix = format!("{}:", path.display());
            let rest = e
                .strip_prefix(&prefix)
                .ok_or_else(|| TestCaseError::fail(format!("not located: {e}")))?;
            let mut parts = rest.splitn(3, ':');
            prop_assert!(parts.next().unwrap().parse::<usize>().is_ok(), "no line in {e}");
            prop_assert!(parts.next().unwrap_or("").parse::<usize>().is_ok(), "no column in {e}");
            return Ok(());
        }
        Ok(Ok(l)) => l,
    };
    let mut short = loaded;
    short.steps = short.steps.min(25);
    match std::panic::catch_unwind(|| simulate(&short).map(|_| ()).map_err(|e| e.to_string())) {
        Err(_) => Err(TestCaseError::fail(format!("{name}: running panicked on:\n{mutant}"))),
        Ok(Err(e)) => check_one_line(name, &e),
        Ok(Ok(())) => Ok(()),
    }
}

fn any_char() -> impl Strategy<Value = char> {
    prop_oneof![
        prop::char::range('\u{0}', '\u{1f}'),
        prop::char::range(' ', '~'),
        Just('\u{202e}'),
        Just('\u{feff}'),
        Just('ü'),
        Just('\u{1F600}'),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn mutated_scenes_never_panic_and_fail_with_one_located_line(scene in 0usize..8, op in 0u8..6, at in 0usize..100_000, choice in 0usize..1000, ch in any_char()) {
        check(scene, op, at, choice, ch)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 20_000, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    #[ignore = "long run: cargo test --release --test hostile_mutations -- --ignored"]
    fn mutated_scenes_long_run(scene in 0usize..8, op in 0u8..6, at in 0usize..100_000, choice in 0usize..1000, ch in any_char()) {
        check(scene, op, at, choice, ch)?;
    }
}
