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

/// Checks a section against the code's table; with `UPDATE_README=1` it rewrites the section
/// instead (`UPDATE_README=1 cargo test --test readme`).
fn check_section(name: &str, want: String) {
    let text = readme();
    let have = section(&text, name);
    if have == want {
        return;
    }
    if std::env::var_os("UPDATE_README").is_some() {
        let updated = text.replacen(
            &format!("<!-- begin {name} -->\n{have}"),
            &format!("<!-- begin {name} -->\n{want}"),
            1,
        );
        std::fs::write(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md"), updated).unwrap();
        return;
    }
    assert_eq!(
        have, want,
        "the README's {name} section differs from the code's table: run UPDATE_README=1 cargo test --test readme"
    );
}

#[test]
fn readme_lists_exactly_the_columns_of_the_table() {
    check_section("columns", passive_impedance::columns_markdown_table());
}

#[test]
fn readme_lists_exactly_the_limits() {
    check_section("limits", passive_impedance::limits::markdown_table());
}

#[test]
fn readme_shows_the_set_up_commands() {
    let r = readme();
    assert!(r.contains("\n    cargo run --release\n") && r.contains("\n    cargo test\n"));
}
