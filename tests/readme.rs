//! The documentation is driven by the code's tables: `docs/columns.md` lists exactly the column
//! table, `docs/limits.md` exactly the limits table, and the README (the front page) shows the
//! two set-up commands and links to both lists.

use std::path::{Path, PathBuf};

fn path(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(file)
}

fn read(file: &str) -> String {
    std::fs::read_to_string(path(file)).unwrap_or_else(|e| panic!("cannot read {file}: {e}"))
}

/// The text between `<!-- begin NAME -->` and `<!-- end NAME -->`.
fn section(text: &str, file: &str, name: &str) -> String {
    let begin = format!("<!-- begin {name} -->\n");
    let a = text.find(&begin).unwrap_or_else(|| panic!("{file} has no {begin}")) + begin.len();
    let b = text[a..]
        .find(&format!("<!-- end {name} -->"))
        .unwrap_or_else(|| panic!("{file} has no <!-- end {name} -->"))
        + a;
    text[a..b].to_string()
}

/// Checks the section `name` of `file` against the code's table; with `UPDATE_README=1` it
/// rewrites the section instead (`UPDATE_README=1 cargo test --test readme`).
fn check_section(file: &str, name: &str, want: String) {
    let text = read(file);
    let have = section(&text, file, name);
    if have == want {
        return;
    }
    if std::env::var_os("UPDATE_README").is_some() {
        let updated = text.replacen(
            &format!("<!-- begin {name} -->\n{have}"),
            &format!("<!-- begin {name} -->\n{want}"),
            1,
        );
        std::fs::write(path(file), updated).unwrap();
        return;
    }
    assert_eq!(
        have, want,
        "the {name} section of {file} differs from the code's table: run UPDATE_README=1 cargo test --test readme"
    );
}

#[test]
fn docs_list_exactly_the_columns_of_the_table() {
    check_section("docs/columns.md", "columns", passive_impedance::columns_markdown_table());
}

#[test]
fn docs_list_exactly_the_limits() {
    check_section("docs/limits.md", "limits", passive_impedance::limits::markdown_table());
}

#[test]
fn readme_shows_the_set_up_commands() {
    let r = read("README.md");
    for command in ["cargo run --release", "cargo test"] {
        assert!(
            r.contains(&format!("\n```sh\n{command}\n```\n")),
            "the README does not show `{command}` in a block of its own"
        );
    }
}

#[test]
fn readme_links_the_tables_and_keeps_them_in_one_place() {
    let r = read("README.md");
    for file in ["docs/columns.md", "docs/limits.md", "docs/crate.md"] {
        assert!(r.contains(&format!("({file})")), "the README does not link {file}");
    }
    for name in ["columns", "limits"] {
        assert!(
            !r.contains(&format!("<!-- begin {name} -->")),
            "the {name} table belongs in docs/{name}.md, not in the README"
        );
    }
}
