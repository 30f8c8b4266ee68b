//! `wholearm sweep`: the local backend. Each point runs in a child process
//! (`wholearm sweep-point`), so that a point that panics or exceeds the
//! sweep's time limit is recorded as such and stopped while the rest go on;
//! a rayon pool of `--jobs` threads keeps that many children running. Every
//! finished point is appended to the results folder's journal at once, so an
//! interrupted run loses at most the points in flight and a rerun skips the
//! finished ones.

use std::collections::BTreeMap;
use std::fs::OpenOptions;
use std::io::{IsTerminal, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use wholearm::sweep::{JOURNAL, Point, PointResult, PointStatus, Sweep, outputs, run_point};

use crate::{BadInput, write_atomic};

/// What the parent sends a `sweep-point` child on its standard input.
#[derive(Serialize, Deserialize)]
struct PointJob {
    point: Point,
    verify: bool,
}

/// `wholearm sweep-point`: read a [`PointJob`] from stdin, print its
/// [`PointResult`] as one JSON line.
pub fn cmd_sweep_point() -> Result<ExitCode, BadInput> {
    let mut text = String::new();
    std::io::stdin()
        .read_to_string(&mut text)
        .map_err(|e| BadInput(format!("stdin: {e}")))?;
    let job: PointJob = serde_json::from_str(&text).map_err(|e| BadInput(format!("stdin: not a sweep point: {e}")))?;
    inject_fault(job.point.index);
    let row = run_point(&job.point, job.verify);
    println!("{}", serde_json::to_string(&row).expect("rows serialise"));
    Ok(ExitCode::SUCCESS)
}

/// Fault injection for the tests of the isolation: with
/// `WHOLEARM_SWEEP_FAULT=panic:I` (or `hang:I`) the child running point `I`
/// panics (or sleeps past any time limit). Unset, this does nothing.
fn inject_fault(index: usize) {
    let Ok(fault) = std::env::var("WHOLEARM_SWEEP_FAULT") else {
        return;
    };
    match fault.split_once(':') {
        Some(("panic", i)) if i.parse() == Ok(index) => panic!("injected fault at point {index}"),
        Some(("hang", i)) if i.parse() == Ok(index) => std::thread::sleep(Duration::from_secs(3600)),
        _ => {}
    }
}

/// The sweep's identity, kept in the results folder as `sweep.json`.
#[derive(Serialize, Deserialize)]
struct Identity {
    digest: String,
    points: usize,
    axes: Vec<String>,
}

/// `wholearm sweep SWEEP --out DIR`.
pub fn cmd_sweep(path: &Path, out: &Path, jobs: Option<usize>, quiet: bool) -> Result<ExitCode, BadInput> {
    let sweep = load_sweep(path)?;
    let points = sweep.points();
    prepare_out_dir(&sweep, out)?;
    let journal = out.join(JOURNAL);
    let mut done = read_journal(&journal, &points);
    let todo: Vec<&Point> = points.iter().filter(|p| !done.contains_key(&p.index)).collect();
    let jobs = jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    if !quiet {
        eprintln!(
            "sweep {}: {} points, {} already done in {}, {} to run on {jobs} job(s)",
            path.display(),
            points.len(),
            done.len(),
            out.display(),
            todo.len()
        );
    }
    let new_rows = run_points(&sweep, &todo, &journal, jobs, quiet)?;
    done.extend(new_rows.into_iter().map(|r| (r.index, r)));
    let rows: Vec<PointResult> = done.into_values().collect();
    for f in outputs(&sweep, &rows).map_err(BadInput)? {
        write_atomic(&out.join(&f.name), &f.bytes)?;
    }
    if !quiet {
        println!("{}", summary(&rows));
        println!(
            "wrote {}/results.csv, results.parquet{}",
            out.display(),
            if sweep.map_axes().is_some() { ", map.html" } else { "" }
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn load_sweep(path: &Path) -> Result<Sweep, BadInput> {
    let text = std::fs::read_to_string(path).map_err(|e| BadInput(format!("{}: cannot read: {e}", path.display())))?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    Sweep::from_json(&text, |base| {
        let p: PathBuf = dir.join(base);
        std::fs::read_to_string(&p).map_err(|e| format!("{}: cannot read: {e}", p.display()))
    })
    .map_err(|e| BadInput(format!("{}: {e}", path.display())))
}

/// Create `out`, or check that it holds this sweep's earlier results.
fn prepare_out_dir(sweep: &Sweep, out: &Path) -> Result<(), BadInput> {
    std::fs::create_dir_all(out).map_err(|e| BadInput(format!("{}: cannot create: {e}", out.display())))?;
    let id_path = out.join("sweep.json");
    let identity = Identity {
        digest: sweep.digest(),
        points: sweep.len(),
        axes: sweep.axis_paths().iter().map(|s| s.to_string()).collect(),
    };
    if let Ok(text) = std::fs::read_to_string(&id_path) {
        let old: Option<Identity> = serde_json::from_str(&text).ok();
        if old.as_ref().map(|o| &o.digest) != Some(&identity.digest) {
            return Err(BadInput(format!(
                "--out {}: holds the results of another sweep (sweep.json differs); choose another folder",
                out.display()
            )));
        }
    }
    write_atomic(
        &id_path,
        &(serde_json::to_string_pretty(&identity).expect("serialises") + "\n"),
    )
}

/// The finished points in the journal that belong to `points` (same index
/// and parameters); a line cut short by an interruption is skipped, so that
/// point runs again.
fn read_journal(journal: &Path, points: &[Point]) -> BTreeMap<usize, PointResult> {
    let text = std::fs::read_to_string(journal).unwrap_or_default();
    text.lines()
        .filter_map(|l| serde_json::from_str::<PointResult>(l).ok())
        .filter(|r| points.get(r.index).is_some_and(|p| p.params == r.params))
        .map(|r| (r.index, r))
        .collect()
}

/// Run `todo` on `jobs` child processes at a time, appending each result to
/// the journal as it comes.
fn run_points(
    sweep: &Sweep,
    todo: &[&Point],
    journal: &Path,
    jobs: usize,
    quiet: bool,
) -> Result<Vec<PointResult>, BadInput> {
    let file = OpenOptions::new()
        .create(true)
        .append(true)
        .open(journal)
        .map_err(|e| BadInput(format!("{}: cannot write: {e}", journal.display())))?;
    let journal_file = Mutex::new(file);
    let progress = Progress::new(todo.len(), quiet);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .expect("a thread pool");
    let limit = Duration::from_secs_f64(sweep.spec.point_time_limit_s);
    let child_threads = if jobs > 1 { Some("1") } else { None };
    let rows: Vec<PointResult> = pool.install(|| {
        todo.par_iter()
            .map(|point| {
                let row = run_child(point, sweep.spec.verify, limit, child_threads);
                let line = serde_json::to_string(&row).expect("rows serialise") + "\n";
                let mut f = journal_file.lock().expect("journal lock");
                // One write per line: a crash leaves at most one cut line.
                let _ = f.write_all(line.as_bytes()).and_then(|_| f.flush());
                drop(f);
                progress.tick(&row);
                row
            })
            .collect()
    });
    progress.finish();
    Ok(rows)
}

/// Run one point in a child process with a time limit.
fn run_child(point: &Point, verify: bool, limit: Duration, threads: Option<&str>) -> PointResult {
    let started = Instant::now();
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => return PointResult::failed(point, PointStatus::Panicked, format!("cannot find own executable: {e}")),
    };
    let mut cmd = Command::new(exe);
    cmd.arg("sweep-point")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(t) = threads {
        cmd.env("RAYON_NUM_THREADS", t);
    }
    let mut child = match cmd.spawn() {
        Ok(c) => c,
        Err(e) => return PointResult::failed(point, PointStatus::Panicked, format!("cannot start a child: {e}")),
    };
    let job = serde_json::to_string(&PointJob {
        point: point.clone(),
        verify,
    })
    .expect("jobs serialise");
    if let Some(mut stdin) = child.stdin.take() {
        let _ = stdin.write_all(job.as_bytes());
    }
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break Some(status),
            Ok(None) if started.elapsed() > limit => {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(5)),
            Err(_) => break None,
        }
    };
    let (mut stdout, mut stderr) = (String::new(), String::new());
    if let Some(mut s) = child.stdout.take() {
        let _ = s.read_to_string(&mut stdout);
    }
    if let Some(mut s) = child.stderr.take() {
        let _ = s.read_to_string(&mut stderr);
    }
    match status {
        None => PointResult::failed(
            point,
            PointStatus::TimedOut,
            format!("stopped after the point time limit of {:.1} s", limit.as_secs_f64()),
        ),
        Some(s) if s.success() => serde_json::from_str(stdout.trim())
            .unwrap_or_else(|e| PointResult::failed(point, PointStatus::Panicked, format!("unreadable result: {e}"))),
        Some(s) => {
            // A panic prints `thread … panicked at FILE:LINE:COL:` and the
            // message on the next line; else keep the last line.
            let lines: Vec<&str> = stderr.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
            let why = match lines.iter().position(|l| l.contains("panicked at")) {
                Some(i) => lines[i..lines.len().min(i + 2)].join(" "),
                None => lines.last().copied().unwrap_or("").to_string(),
            };
            PointResult::failed(point, PointStatus::Panicked, format!("child exited with {s}: {why}"))
        }
    }
}

/// Progress and ETA on stderr: a bar on a terminal, else a line at most
/// every 2 s.
struct Progress {
    total: usize,
    quiet: bool,
    bar: Option<indicatif::ProgressBar>,
    state: Mutex<(usize, Instant, Instant)>,
}

impl Progress {
    fn new(total: usize, quiet: bool) -> Progress {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = indicatif::ProgressBar::new(total as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:30} {pos}/{len} points, {elapsed} elapsed, ETA {eta} {msg}",
                )
                .expect("a valid progress template"),
            );
            bar
        });
        let now = Instant::now();
        Progress {
            total,
            quiet,
            bar,
            state: Mutex::new((0, now, now)),
        }
    }

    fn tick(&self, row: &PointResult) {
        let mut s = self.state.lock().expect("progress lock");
        s.0 += 1;
        if let Some(bar) = &self.bar {
            bar.set_message(format!("(last: {})", row.status.name()));
            bar.inc(1);
        } else if !self.quiet && (s.2.elapsed() > Duration::from_secs(2) || s.0 == self.total) {
            let elapsed = s.1.elapsed().as_secs_f64();
            let eta = elapsed / s.0 as f64 * (self.total - s.0) as f64;
            eprintln!(
                "sweep: {}/{} points, {elapsed:.1} s elapsed, ETA {eta:.0} s",
                s.0, self.total
            );
            s.2 = Instant::now();
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// `N points: …` by status, and how many verified.
fn summary(rows: &[PointResult]) -> String {
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for r in rows {
        *counts.entry(r.status.name()).or_default() += 1;
    }
    let verified = rows.iter().filter(|r| r.passed == Some(true)).count();
    let by_status: Vec<String> = counts.iter().map(|(k, v)| format!("{v} {k}")).collect();
    format!("{} points: {} ({verified} verified)", rows.len(), by_status.join(", "))
}
