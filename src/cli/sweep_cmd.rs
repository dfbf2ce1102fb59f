//! `passive-impedance sweep SWEEP.ron --out DIR [--jobs N] [--shard I/N] [--case K]` and
//! `passive-impedance sweep merge DIR... --out OUT`.

use super::println;
use indicatif::{ProgressBar, ProgressStyle};
use passive_impedance::{Campaign, Progress, SweepReport, merge_sweeps as merge, run_sweep as run, run_sweep_case as run_case_to_folder};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Mutex;

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// The sweep file (RON).
    #[arg(required = true)]
    pub sweep: Option<PathBuf>,
    /// Output folder: the campaign writes OUT/<sweep name>/ (resumed if it exists).
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Threads, 1 to 1024 (default: every core).
    #[arg(long, value_parser = parse_jobs)]
    pub jobs: Option<usize>,
    /// Run only the cases k with k mod N = I (0 ≤ I < N): one task of a job array.
    #[arg(long, value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// Rerun one case with its full logs, figures and replay (OUT/<sweep>_case_<K>/).
    #[arg(long, conflicts_with_all = ["jobs", "shard"])]
    pub case: Option<usize>,
}

#[derive(clap::Subcommand)]
pub enum SweepCommand {
    /// Join the folders of a sweep's shards into OUT/<sweep name>/.
    Merge {
        /// The shards' sweep folders (each OUT/<sweep name>/ of a shard).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
}

fn parse_jobs(s: &str) -> Result<usize, String> {
    let max = passive_impedance::limits::MAX_JOBS;
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => Err(format!("'{s}': 1 to {max} threads")),
    }
}

fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (i, n) = s.split_once('/').ok_or("expected I/N, for example 0/4")?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| "I is not a number")?,
        n.trim().parse().map_err(|_| "N is not a number")?,
    );
    if n == 0 || i >= n {
        return Err(format!("{i}/{n}: need 0 ≤ I < N"));
    }
    Ok((i, n))
}

pub fn run_sweep(args: &SweepArgs) -> Result<(), String> {
    if let Some(SweepCommand::Merge { dirs, out }) = &args.command {
        let report = merge(dirs, out).map_err(|e| e.to_string())?;
        print_report("merged", &report);
        return Ok(());
    }
    let path = args.sweep.as_ref().ok_or("no sweep file")?;
    let campaign = Campaign::load(path).map_err(|e| e.to_string())?;
    if let Some(k) = args.case {
        let (result, dir) = run_case_to_folder(&campaign, k, &args.out)?;
        println(&format!(
            "{}: case {k} (seed {}): {}",
            campaign.sweep().name,
            result.seed,
            values(&result.values)
        ));
        for r in &result.rows {
            println(&format!(
                "  {:<9} made {} J (engine {} J, controller {} J), tank min {} J, unpaid {} J{}",
                r.variant,
                num(r.made),
                num(r.made_engine),
                num(r.made_controller),
                num(r.tank_min),
                num(r.unpaid),
                if r.fault.is_empty() {
                    String::new()
                } else {
                    format!(", fault: {}", r.fault)
                }
            ));
        }
        if let Some(d) = dir {
            println(&format!("  logs → {}", d.display()));
        }
        return Ok(());
    }
    let jobs = args.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .min(passive_impedance::limits::MAX_JOBS)
    });
    let shard = args.shard.unwrap_or((0, 1));
    let bar = Reporter::new(&campaign.sweep().name);
    let report = run(&campaign, &args.out, jobs, shard, &|p| bar.update(p)).map_err(|e| e.to_string())?;
    bar.finish();
    print_report(&format!("{jobs} thread(s)"), &report);
    Ok(())
}

fn values(v: &[(String, String)]) -> String {
    v.iter().map(|(n, x)| format!("{n} = {x}")).collect::<Vec<_>>().join(", ")
}

fn num(x: Option<f64>) -> String {
    x.map_or("–".into(), |x| format!("{x:.3e}"))
}

fn print_report(how: &str, r: &SweepReport) {
    println(&format!(
        "{}: {} of {} cases present ({} run now, {} already complete) in {:.1} s, {how} → {}",
        r.dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default(),
        r.present,
        r.cases,
        r.ran,
        r.skipped,
        r.wall_seconds,
        r.dir.display()
    ));
}

/// A progress bar with rate and ETA on a terminal; plain lines (every tenth) otherwise.
struct Reporter {
    bar: Option<ProgressBar>,
    name: String,
    started: std::time::Instant,
    last_tenth: Mutex<usize>,
}

impl Reporter {
    fn new(name: &str) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(0);
            b.set_style(
                ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} cases, {per_sec}, ETA {eta}")
                    .expect("a valid template")
                    .progress_chars("=> "),
            );
            b.set_message(name.to_string());
            b
        });
        Self {
            bar,
            name: name.to_string(),
            started: std::time::Instant::now(),
            last_tenth: Mutex::new(usize::MAX),
        }
    }

    fn update(&self, p: Progress) {
        if let Some(b) = &self.bar {
            b.set_length(p.total as u64);
            b.set_position(p.done as u64);
            return;
        }
        let tenth = (10 * p.done).checked_div(p.total).unwrap_or(10);
        let mut last = self.last_tenth.lock().expect("not poisoned");
        if *last != tenth {
            *last = tenth;
            let s = self.started.elapsed().as_secs_f64();
            let rate = p.done as f64 / s.max(1e-9);
            let eta = if p.done > 0 {
                format!(", ETA {:.0} s", (p.total - p.done) as f64 / rate)
            } else {
                String::new()
            };
            println(&format!(
                "{}: {}/{} cases ({} %), {rate:.1} cases/s{eta}",
                self.name,
                p.done,
                p.total,
                tenth * 10
            ));
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
