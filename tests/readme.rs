//! The README is driven by the code's tables: its column list is exactly the column table, its
//! limits are exactly the limits table, and it shows the two set-up commands.

fn readme() -> String {
    std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap()
}

/// The text between `<!-- begin NAME -->` and `<!-- end NAME -->`.
fn section(text: &str, name: &str) -> String {
    let begin = format!("<!-- begin {name} -->\n");
    let a = text.find(&begin).unwrap_or_else(|| panic!("README has no {begin}")) + begin.len();
    let b = text[a..].find(&format!("<!-- end {name} -->")).unwrap() + a;
    text[a..b].to_string()
}

#[test]
fn readme_lists_exactly_the_columns_of_the_table() {
    let want = passive_impedance::report::columns::markdown_table();
    assert_eq!(
        section(&readme(), "columns"),
        want,
        "regenerate the README's column list from report::columns::markdown_table()"
    );
}

#[test]
fn readme_lists_exactly_the_limits() {
    let want = passive_impedance::limits::markdown_table();
    assert_eq!(
        section(&readme(), "limits"),
        want,
        "regenerate the README's limits from limits::markdown_table()"
    );
}

#[test]
fn readme_shows_the_set_up_commands() {
    let r = readme();
    assert!(r.contains("\n    cargo run --release\n") && r.contains("\n    cargo test\n"));
}
