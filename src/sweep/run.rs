//! Running a campaign into `OUT/<sweep name>/`: one file per case in `cases/` (written whole or
//! not at all, so a rerun after a crash or a pre-empted job skips exactly the complete ones),
//! then `cases.csv`, `summary.json` and the figure from every case file present. `--shard I/N`
//! runs the cases `k ≡ I (mod N)`; [`merge`] joins the folders of several shards.

use super::Campaign;
use super::cases::{CaseResult, CaseRow};
use crate::report::output::{Holds, OutputError, check_destination, err, is_regular_file};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// How far a campaign is: cases finished (run or found complete) of the cases to do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    /// Cases finished (run or found complete).
    pub done: usize,
    /// Cases to do.
    pub total: usize,
}

/// What a campaign run did.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepReport {
    /// The campaign's output folder.
    pub dir: PathBuf,
    /// Cases of the sweep.
    pub cases: usize,
    /// Cases of this shard.
    pub shard_cases: usize,
    /// Cases run now.
    pub ran: usize,
    /// Cases skipped as already complete (for a merge: the case files copied).
    pub skipped: usize,
    /// Complete cases present in the folder.
    pub present: usize,
    /// Wall-clock time \[s\].
    pub wall_seconds: f64,
}

/// `sweep.json`: which sweep a folder's cases belong to, and the names of the varied values
/// (the columns of `cases.csv`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Identity {
    name: String,
    id: String,
    cases: usize,
    sweep: PathBuf,
    columns: Vec<String>,
}

impl Identity {
    fn of(campaign: &Campaign) -> Self {
        Self {
            name: campaign.sweep.name.clone(),
            id: campaign.id.clone(),
            cases: campaign.len(),
            sweep: campaign.path.clone(),
            columns: campaign.columns(),
        }
    }
}

/// Opens (creating it if needed) `OUT/<name>/` for `campaign`: a folder of another sweep, or one
/// not written by this crate, is refused.
fn open_folder(campaign: &Campaign, out: &Path) -> Result<PathBuf, OutputError> {
    let dir = out.join(&campaign.sweep.name);
    open_or_create(out, &dir, &Identity::of(campaign))?;
    Ok(dir)
}

/// `dir` as a campaign folder of `identity`'s sweep: created if absent, else checked to be one
/// (with the campaign marker) of the same sweep.
fn open_or_create(out: &Path, dir: &Path, identity: &Identity) -> Result<(), OutputError> {
    check_destination(dir, Holds::Campaign)?;
    if !dir.exists() {
        create_folder(out, dir, identity)?;
    }
    check_destination(dir, Holds::Campaign)?;
    let cases = dir.join("cases");
    if !std::fs::symlink_metadata(&cases).is_ok_and(|m| m.is_dir()) {
        return Err(err(
            &cases,
            "is not a folder (a link is not followed); remove the campaign folder or choose another --out",
        ));
    }
    let found = read_identity(dir)?;
    if found.id != identity.id {
        return Err(err(
            dir,
            format!(
                "holds the cases of another sweep (id {}, this one is {}); remove it or choose another --out",
                found.id, identity.id
            ),
        ));
    }
    Ok(())
}

/// Creates `dir` with its marker, `sweep.json` and `cases/` at once (a staging folder renamed
/// into place), so that a crash never leaves a half-made campaign folder; if another shard made
/// it first, that one stands.
fn create_folder(out: &Path, dir: &Path, identity: &Identity) -> Result<(), OutputError> {
    std::fs::create_dir_all(out).map_err(|e| err(out, format!("cannot create the folder: {e}")))?;
    let staging = tempfile::Builder::new()
        .prefix(".staging-")
        .tempdir_in(out)
        .map_err(|e| err(out, format!("cannot create a staging folder: {e}")))?;
    crate::report::output::register(staging.path(), &[]);
    let fill = || -> std::io::Result<()> {
        std::fs::create_dir(staging.path().join("cases"))?;
        std::fs::write(
            staging.path().join("sweep.json"),
            serde_json::to_string_pretty(identity).expect("plain data"),
        )?;
        std::fs::write(
            staging.path().join(Holds::Campaign.marker()),
            "written by passive-impedance sweep; cases are resumed from it\n",
        )?;
        #[cfg(unix)]
        std::fs::set_permissions(staging.path(), std::os::unix::fs::PermissionsExt::from_mode(0o755))?;
        Ok(())
    };
    let placed = fill().and_then(|()| std::fs::rename(staging.path(), dir));
    crate::report::output::unregister(staging.path());
    match placed {
        Ok(()) => {
            let _ = staging.keep();
            Ok(())
        }
        // Another shard made the folder first: that one stands.
        Err(_) if dir.is_dir() => Ok(()),
        Err(e) => Err(err(dir, e.to_string())),
    }
}

/// `sweep.json` of a campaign folder, checked as input from anywhere: a campaign marker, a
/// sweep name, a bounded number of cases, column names that are names.
fn read_identity(dir: &Path) -> Result<Identity, OutputError> {
    if !is_regular_file(&dir.join(Holds::Campaign.marker())) {
        return Err(err(dir, "not a campaign folder of passive-impedance sweep"));
    }
    let path = dir.join("sweep.json");
    if !is_regular_file(&path) {
        return Err(err(&path, "not a campaign folder: no sweep.json file"));
    }
    let text = crate::model::read_bounded(&path, crate::limits::MAX_CAMPAIGN_FILE_BYTES)
        .map_err(|e| err(&path, format!("not a campaign folder: {e}")))?;
    let id: Identity = serde_json::from_str(&text).map_err(|e| err(&path, format!("not a campaign folder: {e}")))?;
    let bad = if !(1..=64).contains(&id.id.len()) || !id.id.bytes().all(|b| b.is_ascii_alphanumeric()) {
        Some("the sweep's id is not a fingerprint".to_string())
    } else if !super::cases::is_sweep_name(&id.name) {
        Some(format!("'{}' is not a sweep name", crate::text::escape(&id.name)))
    } else if !(1..=crate::limits::MAX_SWEEP_CASES).contains(&id.cases) {
        Some(format!("{} cases; 1 to {}", id.cases, crate::limits::MAX_SWEEP_CASES))
    } else if id.columns.len() > crate::limits::MAX_SWEEP_COLUMNS || !id.columns.iter().all(|c| crate::report::output::is_identifier(c)) {
        Some("the column names are not names".to_string())
    } else {
        None
    };
    match bad {
        Some(reason) => Err(err(&path, format!("not a campaign folder: {reason}"))),
        None => Ok(id),
    }
}

/// Writes `path` whole or not at all: `write` fills a temporary file in the same folder (with
/// the same extension), renamed over `path` (a link there is replaced, never written through);
/// readable by all as the run's own outputs are (shards merged on a shared disk).
fn write_atomic_with(path: &Path, write: impl FnOnce(&Path) -> Result<(), String>) -> Result<(), OutputError> {
    let dir = path.parent().expect("a file in a folder");
    let suffix = path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    let mut builder = tempfile::Builder::new();
    builder.prefix(".tmp-").suffix(&suffix);
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o644));
    let tmp = builder.tempfile_in(dir).map_err(|e| err(dir, e.to_string()))?;
    write(tmp.path()).map_err(|e| err(path, e))?;
    tmp.persist(path).map_err(|e| err(path, e.error.to_string()))?;
    Ok(())
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    write_atomic_with(path, |tmp| std::fs::write(tmp, bytes).map_err(|e| e.to_string()))
}

fn case_path(dir: &Path, index: usize) -> PathBuf {
    dir.join("cases").join(format!("{index:07}.json"))
}

/// The case file of `index` if it is complete, of this sweep and has its columns (a case file
/// is small: a larger one is not ours).
fn read_case(dir: &Path, identity: &Identity, index: usize) -> Option<CaseResult> {
    let path = case_path(dir, index);
    if !is_regular_file(&path) {
        return None;
    }
    let text = crate::model::read_bounded(&path, crate::limits::MAX_CAMPAIGN_FILE_BYTES).ok()?;
    let name = crate::report::output::is_identifier;
    // A varied value is a finite number or a name that is not a number ("inf" is neither); the
    // base scene's column holds its name, whatever it reads as.
    let value = |v: &str| v.parse::<f64>().map_or_else(|_| name(v), f64::is_finite);
    serde_json::from_str::<CaseResult>(&text).ok().filter(|c| {
        c.sweep_id == identity.id
            && c.index == index
            && fits_columns(&c.values, &identity.columns)
            && c.values.iter().all(|(n, v)| if n == "scene" { name(v) } else { value(v) })
            && !c.rows.is_empty()
            && c.rows.iter().all(|r| name(&r.variant) && r.wall_seconds >= 0.0)
    })
}

/// The values of a case are the columns, by name and in order.
fn fits_columns(values: &[(String, String)], columns: &[String]) -> bool {
    values.len() == columns.len() && values.iter().zip(columns).all(|((n, _), c)| n == c)
}

/// Runs the cases of `shard` (`(I, N)`: the cases k with k mod N = I) that the folder does not
/// hold complete yet, on `jobs` threads, then writes the results of every case present.
pub fn run(
    campaign: &Campaign,
    out: &Path,
    jobs: usize,
    shard: (usize, usize),
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<SweepReport, OutputError> {
    let started = std::time::Instant::now();
    let (i, n) = shard;
    if n == 0 || i >= n {
        return Err(err(out, format!("shard {i}/{n}: need 0 ≤ I < N")));
    }
    if !(1..=crate::limits::MAX_JOBS).contains(&jobs) {
        return Err(err(out, format!("{jobs} threads: 1 to {}", crate::limits::MAX_JOBS)));
    }
    let dir = open_folder(campaign, out)?;
    let identity = Identity::of(campaign);
    let mine: Vec<usize> = (i..campaign.len()).step_by(n).collect();
    let todo: Vec<usize> = mine.iter().copied().filter(|&k| read_case(&dir, &identity, k).is_none()).collect();
    let total = mine.len();
    let done = AtomicUsize::new(total - todo.len());
    progress(Progress {
        done: done.load(Ordering::Relaxed),
        total,
    });
    let failure: Mutex<Option<OutputError>> = Mutex::new(None);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| err(out, format!("cannot start {jobs} threads: {e}")))?;
    pool.install(|| {
        todo.par_iter().for_each(|&k| {
            let case = campaign.case(k).expect("every index of `todo` is below len");
            let result = campaign.run_case(&case);
            let text = serde_json::to_string(&result).expect("plain data");
            if let Err(e) = write_atomic(&case_path(&dir, k), text.as_bytes()) {
                failure.lock().expect("not poisoned").get_or_insert(e);
            }
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress(Progress { done: d, total });
        })
    });
    if let Some(e) = failure.into_inner().expect("not poisoned") {
        return Err(e);
    }
    let present = write_results(&dir, &identity)?;
    Ok(SweepReport {
        dir,
        cases: campaign.len(),
        shard_cases: total,
        ran: todo.len(),
        skipped: total - todo.len(),
        present,
        wall_seconds: started.elapsed().as_secs_f64(),
    })
}

/// Every complete case of the folder, in index order.
fn collect_cases(dir: &Path, identity: &Identity) -> Vec<CaseResult> {
    (0..identity.cases).filter_map(|k| read_case(dir, identity, k)).collect()
}

/// `cases.csv`, `summary.json` and the figure of the cases present; returns how many.
fn write_results(dir: &Path, identity: &Identity) -> Result<usize, OutputError> {
    let all = collect_cases(dir, identity);
    // Every case read back was checked against the columns (`read_case`).
    let csv = cases_csv(&identity.columns, &all).map_err(|e| err(dir, e.to_string()))?;
    write_atomic(&dir.join("cases.csv"), csv.as_bytes())?;
    let summary = super::run::summary_json(&all, identity.cases, &identity.id, &identity.sweep);
    write_atomic(
        &dir.join("summary.json"),
        serde_json::to_string_pretty(&summary).expect("plain data").as_bytes(),
    )?;
    #[cfg(feature = "plot")]
    write_atomic_with(&dir.join(format!("{}.png", identity.name)), |tmp| super::figure::draw(&all, tmp))?;
    Ok(all.len())
}

/// Joins the folders of several shards of one sweep into `OUT/<name>/` (their case files, then
/// the results of all of them). The folders must hold the same sweep, and so must `OUT/<name>/`
/// if it exists.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<SweepReport, OutputError> {
    let started = std::time::Instant::now();
    let first = dirs.first().ok_or_else(|| err(out, "no folder to merge"))?;
    let identity = read_identity(first)?;
    for d in dirs {
        let other = read_identity(d)?;
        // The same sweep, whatever path each shard ran it from.
        let same =
            (&other.name, &other.id, other.cases, &other.columns) == (&identity.name, &identity.id, identity.cases, &identity.columns);
        if !same {
            return Err(err(d, format!("holds another sweep (id {}, not {})", other.id, identity.id)));
        }
    }
    let dest = out.join(&identity.name);
    open_or_create(out, &dest, &identity)?;
    let same_folder = |d: &Path| d.canonicalize().ok() == dest.canonicalize().ok();
    let mut copied = 0;
    for d in dirs.iter().filter(|d| !same_folder(d)) {
        for k in 0..identity.cases {
            if read_case(&dest, &identity, k).is_none()
                && let Some(c) = read_case(d, &identity, k)
            {
                write_atomic(&case_path(&dest, k), serde_json::to_string(&c).expect("plain data").as_bytes())?;
                copied += 1;
            }
        }
    }
    let present = write_results(&dest, &identity)?;
    Ok(SweepReport {
        dir: dest,
        cases: identity.cases,
        shard_cases: identity.cases,
        ran: 0,
        skipped: copied,
        present,
        wall_seconds: started.elapsed().as_secs_f64(),
    })
}

/// Reruns case `index` with its full logs, figures and replay in `OUT/<sweep>_case_<index>/`;
/// returns the case's rows (the same numbers as in `cases.csv`) and the folder.
pub fn run_case_to_folder(campaign: &Campaign, index: usize, out: &Path) -> Result<(CaseResult, Option<PathBuf>), String> {
    let Some(case) = campaign.case(index) else {
        return Err(format!(
            "{}: case {index}: the sweep has {} cases (0 to {})",
            crate::text::path(&campaign.path),
            campaign.len(),
            campaign.len().saturating_sub(1)
        ));
    };
    let result = campaign.run_case(&case);
    let dir = match &case.scene {
        Ok(scene) => {
            let mut named = scene.clone();
            named.scene.name = format!("{}_case_{index}", campaign.sweep.name);
            match crate::scene::run::run_to_folder(&named, out, true) {
                Ok((dir, _)) => Some(dir),
                Err(crate::scene::run::RunError::Fault { .. }) => Some(out.join(&named.scene.name)),
                Err(e) => return Err(e.to_string()),
            }
        }
        Err(_) => None,
    };
    Ok((result, dir))
}

/// The value of an optional number in a CSV cell (empty if none).
fn cell(x: Option<f64>) -> String {
    x.map_or_else(String::new, |x| x.to_string())
}

/// The first characters that make a spreadsheet read a cell's text as a formula.
const FORMULA_START: [char; 4] = ['=', '+', '-', '@'];

/// A CSV cell for text: quoted, quotes doubled, control characters escaped, and guarded by a
/// leading `'` where a spreadsheet would read it as a formula.
fn text_cell(s: &str) -> String {
    if s.is_empty() {
        return String::new();
    }
    let guard = if s.starts_with(FORMULA_START) { "'" } else { "" };
    format!("\"{guard}{}\"", crate::text::escape(s).replace('"', "\"\""))
}

/// A CSV cell for a value or a name: as it is, unless it needs quoting (or, for text that a
/// spreadsheet would read as a formula, the guard of [`text_cell`]; numbers stay as they are).
fn value_cell(s: &str) -> String {
    if s.starts_with(FORMULA_START) && !s.parse::<f64>().is_ok_and(f64::is_finite) {
        text_cell(s)
    } else if s.bytes().all(|b| b.is_ascii_graphic() && b != b',' && b != b'"') {
        s.to_string()
    } else {
        format!("\"{}\"", crate::text::escape(s).replace('"', "\"\""))
    }
}

/// One row per case and variant: the case, its seed and varied values (`columns`), then the
/// figures. A case whose values are not the `columns`, by name and in order, is refused (its
/// rows would not fit the header).
pub fn cases_csv(columns: &[String], all: &[CaseResult]) -> Result<String, crate::FieldError> {
    for (k, c) in all.iter().enumerate() {
        if !fits_columns(&c.values, columns) {
            return Err(crate::FieldError::new(
                format!("all[{k}].values"),
                format!(
                    "case {} varies {} values that are not the {} columns",
                    c.index,
                    c.values.len(),
                    columns.len()
                ),
            ));
        }
    }
    let mut out = String::from("case,seed");
    for n in columns {
        out += &format!(",{}", value_cell(n));
    }
    out += ",variant,made_total,made_engine,made_controller,tank_min,unpaid_energy,final_primary_error,final_null_error,fault,wall_seconds";
    // Campaigns with people: their contacts' figures (`HumanTotals`).
    let humans = all.iter().flat_map(|c| &c.rows).any(|r| r.human.is_some());
    if humans {
        out += ",human_energy_onset_max,human_energy_transferred_max,human_energy_limit,human_force_max,human_force_limit,human_contacts";
    }
    out += "\n";
    for c in all {
        for r in &c.rows {
            out += &format!("{},{}", c.index, c.seed);
            for (_, v) in &c.values {
                out += &format!(",{}", value_cell(v));
            }
            out += &format!(
                ",{},{},{},{},{},{},{},{},{},{}",
                value_cell(&r.variant),
                cell(r.made),
                cell(r.made_engine),
                cell(r.made_controller),
                cell(r.tank_min),
                cell(r.unpaid),
                cell(r.final_primary_error),
                cell(r.final_null_error),
                text_cell(&r.fault),
                r.wall_seconds
            );
            if humans {
                match &r.human {
                    Some(h) => {
                        out += &format!(
                            ",{},{},{},{},{},{}",
                            h.energy_onset_max, h.energy_transferred_max, h.energy_limit, h.force_max, h.force_limit, h.contacts
                        )
                    }
                    None => out += ",,,,,,",
                }
            }
            out += "\n";
        }
    }
    Ok(out)
}

/// Quantiles of a sample (nearest rank).
fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let k = ((q * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1);
    Some(sorted[k])
}

fn stats(mut xs: Vec<f64>) -> serde_json::Value {
    xs.sort_by(f64::total_cmp);
    serde_json::json!({
        "min": quantile(&xs, 0.0),
        "median": quantile(&xs, 0.5),
        "p99": quantile(&xs, 0.99),
        "max": quantile(&xs, 1.0),
    })
}

/// `s` as one word of a POSIX shell command: as it is if plain, else single-quoted.
fn shell_word(s: &str) -> String {
    if !s.is_empty() && s.bytes().all(|b| b.is_ascii_alphanumeric() || b"_-./+:=@%,".contains(&b)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The worst `k` cases of a variant by `key`, with the command that reruns each.
fn worst(all: &[CaseResult], variant: &str, key: fn(&CaseRow) -> Option<f64>, sweep: &Path, k: usize) -> Vec<serde_json::Value> {
    let mut rows: Vec<(&CaseResult, f64)> = all
        .iter()
        .filter_map(|c| c.rows.iter().find(|r| r.variant == variant).and_then(key).map(|x| (c, x)))
        .collect();
    rows.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.index.cmp(&b.0.index)));
    rows.iter()
        .take(k)
        .map(|(c, x)| {
            serde_json::json!({
                "case": c.index,
                "seed": c.seed,
                "value": x,
                "values": c.values.iter().map(|(n, v)| (n.clone(), serde_json::Value::String(v.clone()))).collect::<serde_json::Map<_, _>>(),
                "rerun": format!("passive-impedance sweep {} --case {} --out out", shell_word(&sweep.to_string_lossy()), c.index),
            })
        })
        .collect()
}

/// `summary.json`: per variant the distribution of the energy made and of the tank minimum,
/// the faults, and the worst cases to rerun.
pub(super) fn summary_json(all: &[CaseResult], cases: usize, id: &str, sweep: &Path) -> serde_json::Value {
    let per_variant: Vec<serde_json::Value> = super::cases::variant_names(all)
        .iter()
        .map(|v| {
            let rows: Vec<&CaseRow> = all.iter().flat_map(|c| &c.rows).filter(|r| &r.variant == v).collect();
            let of = |f: fn(&CaseRow) -> Option<f64>| rows.iter().filter_map(|r| f(r)).collect::<Vec<f64>>();
            let people: Vec<&crate::report::summary::HumanTotals> = rows.iter().filter_map(|r| r.human.as_ref()).collect();
            let humans = (!people.is_empty()).then(|| {
                serde_json::json!({
                    "cases_over_energy_limit": people.iter().filter(|h| h.over_energy_limit > 0).count(),
                    "cases_over_force_limit": people.iter().filter(|h| h.over_force_limit > 0).count(),
                    "cases_with_contact": people.iter().filter(|h| h.contacts > 0).count(),
                    "energy_onset_max": stats(people.iter().map(|h| h.energy_onset_max).collect()),
                    "energy_transferred_max": stats(people.iter().map(|h| h.energy_transferred_max).collect()),
                    "force_max": stats(people.iter().map(|h| h.force_max).collect()),
                })
            });
            serde_json::json!({
                "humans": humans,
                "variant": v,
                "cases": rows.len(),
                "faults": rows.iter().filter(|r| !r.fault.is_empty()).count(),
                "made_total": stats(of(|r| r.made)),
                "made_controller": stats(of(|r| r.made_controller)),
                "made_engine": stats(of(|r| r.made_engine)),
                "tank_min": stats(of(|r| r.tank_min)),
                "cases_making_more_than_1e-6_J": of(|r| r.made_controller).iter().filter(|x| **x > 1e-6).count(),
                "wall_seconds": of(|r| Some(r.wall_seconds)).iter().sum::<f64>(),
                "worst_by_made_total": worst(all, v, |r| r.made, sweep, 5),
                "worst_by_made_controller": worst(all, v, |r| r.made_controller, sweep, 5),
            })
        })
        .collect();
    serde_json::json!({
        "sweep_id": id,
        "cases": cases,
        "complete": all.len(),
        "variants": per_variant,
    })
}
