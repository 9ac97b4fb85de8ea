//! `coordinator run JOB.json|JOB.toml [--local-workers N] [--db FILE]`: the embedded
//! default. Starts N worker services in this process on `127.0.0.1:0` (reached over HTTP
//! like remote ones), runs the job with a progress bar, prints the job with its result as
//! JSON on stdout and writes the report folder.
//!
//! The job is found again by its canonical request: run the same file with the same
//! database after Ctrl-C and the search resumes (no stored point simulated again); run it
//! after it finished and the stored result is printed without searching.
//!
//! A campaign file (TOML with `[[job]]` / `[[fixed]]` entries, `examples/README.md`) is
//! submitted as `POST /v1/campaigns` would be ([`coordinator::campaign::Campaigns::submit`]: stored in
//! the database's `campaigns` table, jobs found again by canonical request, fixed
//! evaluations stored in `fixed_evaluations` and never simulated twice), runs all its jobs
//! concurrently and its fixed evaluations over the same pool, then writes the campaign
//! report ([`coordinator::figures`]) into the report folder.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use coordinator::jobs::Found;
use coordinator::jobs::Progress;
use coordinator::local::LocalWorker;
use coordinator::metrics::Served;
use coordinator::search::{Local, Method};
use coordinator::spec::JobSpec;
use coordinator::{App, Config, Error};
use indicatif::{ProgressBar, ProgressStyle};
use proto::JobStatus;

/// Arguments of `coordinator run`.
#[derive(clap::Args)]
pub struct Args {
    /// The job: a `POST /v1/jobs` body as JSON, or the same as TOML; or a campaign TOML.
    /// Its `optimizer.method` is `powell` (the default), `lbfgsb` (L-BFGS-B over the
    /// densities, with the workers' exact gradient) or `global` (a screen of binary
    /// layouts, then `polish_method` `powell` or `lbfgsb` from the best).
    job: PathBuf,
    /// Worker services to start in this process.
    #[arg(long, default_value_t = 1)]
    local_workers: usize,
    /// Slots of each local worker, and the slots assumed of each `--worker` [default: local
    /// workers share the cores one slot per core, one thread each (on the reduced cell a
    /// second thread hardly shortens an evaluation, a second slot doubles throughput);
    /// `--worker`s get 1].
    #[arg(long)]
    slots: Option<usize>,
    /// Remote workers to use as well (repeatable).
    #[arg(long = "worker", value_name = "URL")]
    workers: Vec<String>,
    /// A PEM CA certificate (or bundle) to trust, besides the public roots, for https
    /// --workers.
    #[arg(long, value_name = "FILE")]
    ca_cert: Option<PathBuf>,
    /// SQLite database (default: JOB's file name with extension `.db`, beside it).
    #[arg(long)]
    db: Option<PathBuf>,
    /// Report folder (default: JOB's file name with `-report`, beside it).
    #[arg(long)]
    report: Option<PathBuf>,
    /// No progress bar (and no progress lines).
    #[arg(long)]
    quiet: bool,
    /// With stderr not a terminal (nohup, SLURM, CI logs): print one plain progress line
    /// every this many seconds, and at each phase change, instead of the bar.
    #[arg(long, default_value_t = 10.0, value_name = "SECONDS")]
    progress_every: f64,
    /// Print the job as JSON (`GET /v1/jobs/{id}`, result included) instead of the summary
    /// (the report's `result.json` holds it either way).
    #[arg(long)]
    json: bool,
    /// Seconds to wait for a first worker to answer its health check; then the run fails
    /// with every worker tried and why.
    #[arg(long, default_value_t = 60.0, value_name = "SECONDS")]
    worker_wait: f64,
}

fn read_job(path: &Path) -> Result<proto::JobRequest, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let is_toml = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    if is_toml {
        toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    } else {
        coordinator::api::parse_json(text.as_bytes())
            .map_err(|e| format!("{}: {e}", path.display()))
    }
}

fn beside(job: &Path, suffix: &str) -> PathBuf {
    let stem = job
        .file_stem()
        .map_or_else(|| "job".into(), |s| s.to_string_lossy().into_owned());
    job.with_file_name(format!("{stem}{suffix}"))
}

fn bar(quiet: bool, maxfev: Option<u64>) -> ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = match maxfev {
        Some(n) => ProgressBar::new(n),
        None => ProgressBar::new_spinner(),
    };
    let template = if maxfev.is_some() {
        "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} evaluations, {per_sec}, best {msg}"
    } else {
        "{spinner} [{elapsed_precise}] {pos} evaluations, {per_sec}, best {msg}"
    };
    if let Ok(style) = ProgressStyle::with_template(template) {
        pb.set_style(style);
    }
    pb.enable_steady_tick(Duration::from_millis(200));
    pb
}

/// Progress for a log (stderr not a terminal): one plain line, no escapes, every `every`
/// and whenever the phase changes: phase, evaluations and their rate, the best delta, and an
/// ETA where one is known (the screen's layouts left, or a single search's `maxfev`).
struct PlainProgress {
    every: Duration,
    started: Instant,
    last: Option<Instant>,
    phase: Option<proto::Phase>,
}

impl PlainProgress {
    fn new(every: Duration) -> PlainProgress {
        PlainProgress {
            every,
            started: Instant::now(),
            last: None,
            phase: None,
        }
    }

    /// The line to print now, if one is due.
    fn line(
        &mut self,
        evaluations: u64,
        best: f64,
        progress: Option<&proto::JobProgress>,
        limit: Option<u64>,
    ) -> Option<String> {
        let now = Instant::now();
        let phase = progress.map(|p| p.phase);
        let changed = phase.is_some() && phase != self.phase;
        let due = self
            .last
            .is_none_or(|t| now.duration_since(t) >= self.every);
        if !changed && !due {
            return None;
        }
        self.last = Some(now);
        self.phase = phase.or(self.phase);
        let elapsed = now.duration_since(self.started).as_secs_f64();
        let rate = if elapsed > 0.0 {
            evaluations as f64 / elapsed
        } else {
            0.0
        };
        let mut line = format!(
            "[{:>6.0} s] {}: {evaluations} evaluations ({rate:.1}/s)",
            elapsed,
            self.phase
                .map_or_else(|| "starting".to_owned(), |p| p.to_string())
        );
        if best.is_finite() {
            line.push_str(&format!(", best delta {best:.6e}"));
        }
        let left = match progress {
            Some(p) if p.phase == proto::Phase::Screen => {
                line.push_str(&format!(", screen {}/{}", p.screen_done, p.screen_total));
                Some(p.screen_total.saturating_sub(p.screen_done))
            }
            Some(p) if p.starts_total > 1 => {
                line.push_str(&format!(
                    ", {} running, {}/{} done",
                    p.starts_running, p.starts_done, p.starts_total
                ));
                None
            }
            _ => limit.map(|l| l.saturating_sub(evaluations)),
        };
        if let Some(left) = left.filter(|_| rate > 0.0) {
            line.push_str(&format!(", ETA {:.0} s", left as f64 / rate));
        }
        Some(line)
    }
}

/// The progress bar's account of a multi-phase search: the screen's count while it runs,
/// then the local (Powell or L-BFGS-B) searches running and done.
fn phase_text(p: &proto::JobProgress) -> String {
    match p.phase {
        proto::Phase::Screen => format!(" | screen {}/{}", p.screen_done, p.screen_total),
        _ if p.starts_total > 1 || p.screen_total > 0 => format!(
            " | {}: {} running, {}/{} done",
            p.phase, p.starts_running, p.starts_done, p.starts_total
        ),
        _ => String::new(),
    }
}

/// Runs `coordinator run`.
pub async fn run(args: Args) -> ExitCode {
    super::init_logging("warn");
    let is_campaign = args
        .job
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"))
        && std::fs::read_to_string(&args.job).is_ok_and(|t| coordinator::campaign::is_campaign(&t));
    if is_campaign {
        return run_campaign(args).await;
    }
    let request = match read_job(&args.job) {
        Ok(r) => r,
        Err(e) => return super::fail(&e),
    };
    let spec = match JobSpec::new(request) {
        Ok(s) => s,
        Err(e) => return super::fail(&format!("{}: {e}", args.job.display())),
    };
    let (db, report_dir) = paths(&args);
    let (locals, workers) = match start_workers(&args).await {
        Ok(w) => w,
        Err(code) => return code,
    };
    let code = drive(&args, &spec, db, report_dir, workers).await;
    for w in locals {
        w.stop().await;
    }
    code
}

async fn drive(
    args: &Args,
    spec: &JobSpec,
    db: PathBuf,
    report_dir: PathBuf,
    workers: Vec<String>,
) -> ExitCode {
    let app = match start_app(args, &db, workers).await {
        Ok(a) => a,
        Err(code) => return code,
    };
    let mut events = app.jobs().subscribe();
    let id = match app.jobs().find_or_create(spec).await {
        Ok((id, found)) => {
            match found {
                Found::Created => {}
                Found::Resumed(status) => {
                    eprintln!("resuming job {id} ({status}) from {}", db.display());
                }
                Found::Existing(JobStatus::Succeeded) => {
                    eprintln!("job {id} already finished in {}", db.display());
                }
                Found::Existing(_) => eprintln!("resuming job {id} from {}", db.display()),
            }
            id
        }
        Err(e @ (Error::InvalidRequest(_) | Error::InvalidExperiment(_) | Error::TooLarge(_))) => {
            return super::fail(&e.to_string())
        }
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };

    // A single search's evaluations are bounded by maxfev (Powell) or maxfun (L-BFGS-B); a
    // multi-start or global job's are not known ahead, so it gets a spinner with its phase
    // in the message.
    let limit = match spec.method {
        Method::Single(Local::Powell) => spec.request.optimizer.maxfev,
        Method::Single(Local::Lbfgsb) => spec.request.optimizer.maxfun,
        Method::MultiStart(..) | Method::Global { .. } => None,
    };
    let pb = bar(args.quiet, limit);
    let mut plain = (!args.quiet && !std::io::stderr().is_terminal())
        .then(|| PlainProgress::new(Duration::from_secs_f64(args.progress_every.max(0.1))));
    let mut evaluations = 0u64;
    let mut best = f64::INFINITY;
    let mut replayed = 0u64;
    let signal = super::shutdown_signal();
    tokio::pin!(signal);
    let ready = await_workers(&app, args);
    tokio::pin!(ready);
    let mut workers_ready = false;
    loop {
        tokio::select! {
            r = &mut ready, if !workers_ready => {
                workers_ready = true;
                if let Err(why) = r {
                    pb.abandon();
                    eprintln!("error: {why}");
                    app.shutdown().await;
                    return ExitCode::from(1);
                }
            }
            () = &mut signal => {
                pb.abandon_with_message(format!("{best:.6e} (interrupted)"));
                app.shutdown().await;
                eprintln!(
                    "interrupted; every evaluation so far is stored in {}: run the same \
                     command again to resume",
                    db.display()
                );
                return ExitCode::from(130);
            }
            ev = events.recv() => match ev {
                Ok(Progress { job_id, value, served, .. }) if job_id == id => {
                    if served == Served::Replay {
                        replayed += 1;
                    }
                    if value < best {
                        best = value;
                    }
                    pb.inc(1);
                    evaluations += 1;
                    let progress = app.jobs().progress(&id);
                    let phase = progress.as_ref().map(phase_text).unwrap_or_default();
                    pb.set_message(format!("{best:.6e}{phase}"));
                    if let Some(line) = plain
                        .as_mut()
                        .and_then(|p| p.line(evaluations, best, progress.as_ref(), limit))
                    {
                        eprintln!("{line}");
                    }
                }
                Ok(_) | Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                Err(_) => break,
            },
            () = tokio::time::sleep(Duration::from_millis(250)) => {
                if !app.jobs().is_active(&id) {
                    break;
                }
                let progress = app.jobs().progress(&id);
                if let Some(line) = plain
                    .as_mut()
                    .and_then(|p| p.line(evaluations, best, progress.as_ref(), limit))
                {
                    eprintln!("{line}");
                }
            }
        }
    }
    pb.finish_and_clear();
    if replayed > 0 {
        eprintln!("replayed {replayed} stored evaluations");
    }
    let code = finish(&app, &id, &report_dir, args.json).await;
    app.shutdown().await;
    code
}

async fn finish(app: &App, id: &str, report_dir: &Path, json: bool) -> ExitCode {
    let job = match app.store().job(id).await {
        Ok(Some(j)) => j,
        Ok(None) => {
            eprintln!("error: job {id} vanished");
            return ExitCode::from(1);
        }
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let view = match app.jobs().view(&job).await {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    if json {
        match serde_json::to_string_pretty(&view) {
            Ok(s) => println!("{s}"),
            Err(e) => eprintln!("error: {e}"),
        }
    }
    if job.status != JobStatus::Succeeded {
        eprintln!(
            "job {id} {}: {}",
            job.status,
            job.error.as_deref().unwrap_or("no error recorded")
        );
        return ExitCode::from(1);
    }
    match coordinator::report::write(app.store(), Some(app.pool()), id, report_dir, "").await {
        Ok(r) => {
            if !json {
                let spec = JobSpec::from_stored(&job.spec).ok();
                print!("{}", summary(&view, spec.as_ref(), &r.dir));
            } else {
                eprintln!("report: {}", r.dir.display());
            }
            if r.spectrum.is_none() {
                eprintln!("(spectrum.png could not be drawn; see the log)");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: report: {e}");
            ExitCode::from(1)
        }
    }
}

/// What a person wants after a run: the result in three lines and where the rest is.
fn summary(view: &proto::Job, spec: Option<&JobSpec>, report: &Path) -> String {
    let Some(r) = &view.result else {
        return format!(
            "job {} {}\nreport: {}\n",
            view.id,
            view.status,
            report.display()
        );
    };
    // The result's densities, d(x) of the point SciPy returns.
    let densities = spec.map(|s| s.map.densities(&r.x));
    let wall = match (
        proto::timestamp::epoch_seconds(&view.created_at),
        proto::timestamp::epoch_seconds(&view.updated_at),
    ) {
        (Some(a), Some(b)) => format!(", {:.1} s wall", b - a),
        _ => String::new(),
    };
    let mut out = format!(
        "job {} ({}) {}: delta = {:.6}, nfev {}, nit {}{wall}\n",
        view.name, view.id, view.status, r.fun, r.nfev, r.nit
    );
    let list = |v: &[f64]| {
        v.iter()
            .map(|d| format!("{d:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    match densities {
        Some(d) => out.push_str(&format!("densities: [{}]\n", list(&d))),
        None => out.push_str(&format!("x: [{}]\n", list(&r.x))),
    }
    out.push_str(&format!(
        "report: {} (result.json holds the whole job)\n",
        report.display()
    ));
    out
}

/// Waits until some worker of the pool passes its health check, at most `--worker-wait`;
/// else the error names every worker and why it did not answer.
async fn await_workers(app: &App, args: &Args) -> Result<(), String> {
    let wait = Duration::try_from_secs_f64(args.worker_wait)
        .map_err(|_| format!("--worker-wait: not a duration: {}", args.worker_wait))?;
    let started = std::time::Instant::now();
    loop {
        let views = app.pool().views();
        if views.iter().any(|w| w.healthy) {
            return Ok(());
        }
        if started.elapsed() >= wait {
            let client = net::tls::client_builder(args.ca_cert.as_deref())
                .map_err(|e| e.to_string())?
                .timeout(Duration::from_secs(2))
                .build()
                .map_err(|e| e.to_string())?;
            let mut why = format!(
                "no worker answered within {:.0} s (--worker-wait):",
                wait.as_secs_f64()
            );
            if views.is_empty() {
                why.push_str("\n  no worker at all: pass --local-workers N or --worker URL");
            }
            for w in views {
                let reason = match client.get(format!("{}/healthz", w.url)).send().await {
                    Ok(r) => format!("answered {}", r.status()),
                    Err(e) => {
                        let mut msg = e.to_string();
                        let mut source = std::error::Error::source(&e);
                        while let Some(s) = source {
                            msg = format!("{msg}: {s}");
                            source = s.source();
                        }
                        msg
                    }
                };
                why.push_str(&format!("\n  {}: {reason}", w.url));
            }
            return Err(why);
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn start_app(args: &Args, db: &Path, workers: Vec<String>) -> Result<App, ExitCode> {
    App::start(Config {
        db: db.to_owned(),
        workers,
        static_slots: u32::try_from(args.slots.unwrap_or(1).max(1)).unwrap_or(1),
        token: None,
        pool: coordinator::pool::PoolConfig {
            worker_token: super::env_token("PCO_WORKER_TOKEN"),
            ca_cert: args.ca_cert.clone(),
            ..Default::default()
        },
        ..Config::default()
    })
    .await
    .map_err(|e| {
        eprintln!("error: {}: {e}", db.display());
        ExitCode::from(1)
    })
}

/// The database and report folder: the flags, else beside the job file.
fn paths(args: &Args) -> (PathBuf, PathBuf) {
    let db = args.db.clone().unwrap_or_else(|| beside(&args.job, ".db"));
    let report_dir = args
        .report
        .clone()
        .unwrap_or_else(|| beside(&args.job, "-report"));
    (db, report_dir)
}

/// Starts the local workers and lists every worker URL (local, then `--worker`).
async fn start_workers(args: &Args) -> Result<(Vec<LocalWorker>, Vec<String>), ExitCode> {
    let slots = args.slots.unwrap_or_else(|| {
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        (cores / args.local_workers.max(1)).max(1)
    });
    let locals = match LocalWorker::start_many(args.local_workers, slots).await {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: cannot start local workers: {e}");
            return Err(ExitCode::from(1));
        }
    };
    if locals.is_empty() && args.workers.is_empty() {
        return Err(super::fail(
            "no workers: pass --local-workers N (N >= 1) or --worker URL",
        ));
    }
    let mut workers: Vec<String> = locals.iter().map(|w| w.url.clone()).collect();
    workers.extend(args.workers.iter().cloned());
    Ok((locals, workers))
}

/// `coordinator run CAMPAIGN.toml`.
async fn run_campaign(args: Args) -> ExitCode {
    let campaign = match coordinator::campaign::Campaign::read(&args.job) {
        Ok(c) => c,
        Err(e) => return super::fail(&e.to_string()),
    };
    let (db, report_dir) = paths(&args);
    let (locals, workers) = match start_workers(&args).await {
        Ok(w) => w,
        Err(code) => return code,
    };
    let code = match start_app(&args, &db, workers).await {
        Err(code) => code,
        Ok(app) => {
            let quiet = args.quiet;
            let say = move |m: &str| {
                if !quiet {
                    eprintln!("{m}");
                }
            };
            let signal = super::shutdown_signal();
            let ready = await_workers(&app, &args);
            let code = tokio::select! {
                Err(why) = ready => {
                    eprintln!("error: {why}");
                    ExitCode::from(1)
                }
                () = signal => {
                    eprintln!(
                        "interrupted; every evaluation so far is stored in {}: run the same \
                         command again to resume",
                        db.display()
                    );
                    ExitCode::from(130)
                }
                r = app.campaigns().run(
                    &campaign,
                    &say,
                    Duration::from_secs_f64(args.progress_every.max(0.1)),
                ) => match r {
                    Err(e) => {
                        eprintln!("error: {e}");
                        ExitCode::from(1)
                    }
                    Ok(outcome) => {
                        for (id, why) in outcome.failed_jobs.iter().chain(&outcome.failed_fixed) {
                            eprintln!("{id}: {why}");
                        }
                        let origin = format!("Database: `{}`.", db.display());
                        match coordinator::report::campaign::write(
                            app.store(),
                            &campaign,
                            &report_dir,
                            &origin,
                        )
                        .await
                        {
                            Ok(w) => {
                                eprintln!("report: {}", w.markdown.display());
                                println!("{}", w.markdown.display());
                            }
                            Err(e) => eprintln!("error: report: {e}"),
                        }
                        if outcome.failed_jobs.is_empty() && outcome.failed_fixed.is_empty() {
                            ExitCode::SUCCESS
                        } else {
                            ExitCode::from(1)
                        }
                    }
                },
            };
            app.shutdown().await;
            code
        }
    };
    for w in locals {
        w.stop().await;
    }
    code
}
