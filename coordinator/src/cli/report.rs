//! `coordinator report CAMPAIGN.toml|JOB.toml|JOB.json --db FILE [--out DIR]` and
//! `coordinator report --job ID --db FILE [--out DIR]`: the report of what the database
//! holds, no worker needed.
//!
//! - A campaign: its Markdown + PNG report (fixed evaluations are those stored for the
//!   campaign of the file's name).
//! - A job (its file, found by its canonical request, or its id): the files `coordinator
//!   run` writes for it, by the same function ([`coordinator::report::write`]).
//!
//! Exit codes: 0 written; 1 nothing of it in the database (the message names what was
//! looked for) or the report failed; 2 bad arguments or an unreadable input file.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use coordinator::campaign::Campaign;
use coordinator::spec::JobSpec;
use coordinator::store::Store;

/// Arguments of `coordinator report`.
#[derive(clap::Args)]
pub struct Args {
    /// A campaign TOML, or one job (JSON or TOML).
    #[arg(required_unless_present = "job", conflicts_with = "job")]
    input: Option<PathBuf>,
    /// The id of a job in the database, instead of a file.
    #[arg(long, value_name = "ID")]
    job: Option<String>,
    /// The SQLite database the run used.
    #[arg(long)]
    db: PathBuf,
    /// Output folder (created); default: beside the file, its name with `-report`
    /// (`coordinator run`'s default), or `job-ID-report` for `--job`.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// What to report.
enum Target {
    Campaign(Campaign),
    /// A job file: its spec and the name it is known by.
    JobFile(Box<JobSpec>, String),
    JobId(String),
}

fn read(input: &Path) -> Result<Target, String> {
    let text = std::fs::read_to_string(input)
        .map_err(|e| format!("{}: cannot read: {e}", input.display()))?;
    let is_toml = input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    if is_toml && coordinator::campaign::is_campaign(&text) {
        return Campaign::read(input)
            .map(Target::Campaign)
            .map_err(|e| e.to_string());
    }
    let request: proto::JobRequest = if is_toml {
        toml::from_str(&text).map_err(|e| format!("{}: {e}", input.display()))?
    } else {
        coordinator::api::parse_json(text.as_bytes())
            .map_err(|e| format!("{}: {e}", input.display()))?
    };
    let spec = JobSpec::new(request).map_err(|e| format!("{}: {e}", input.display()))?;
    let name = spec
        .request
        .name
        .clone()
        .unwrap_or_else(|| input.display().to_string());
    Ok(Target::JobFile(Box::new(spec), name))
}

/// The default output folder.
fn default_out(args: &Args) -> PathBuf {
    match (&args.input, &args.job) {
        (Some(input), _) => {
            let stem = input
                .file_stem()
                .map_or_else(|| "job".into(), |s| s.to_string_lossy().into_owned());
            input.with_file_name(format!("{stem}-report"))
        }
        (None, Some(id)) => PathBuf::from(format!(
            "job-{}-report",
            coordinator::report::campaign::sanitize(id)
        )),
        (None, None) => PathBuf::from("report"),
    }
}

/// Runs `coordinator report`.
pub async fn run(args: Args) -> ExitCode {
    super::init_logging("warn");
    let target = match (&args.input, &args.job) {
        (_, Some(id)) => Target::JobId(id.clone()),
        (Some(input), None) => match read(input) {
            Ok(t) => t,
            Err(e) => return super::fail(&e),
        },
        (None, None) => return super::fail("give a JOB or CAMPAIGN file, or --job ID"),
    };
    if !args.db.exists() {
        return super::fail(&format!("{}: no such database", args.db.display()));
    }
    let store = match Store::open(&args.db, false).await {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {}: {e}", args.db.display());
            return ExitCode::from(1);
        }
    };
    let out = args.out.clone().unwrap_or_else(|| default_out(&args));
    let code = report(&store, target, &args.db, &out).await;
    store.close().await;
    code
}

async fn report(store: &Store, target: Target, db: &Path, out: &Path) -> ExitCode {
    let origin = format!("Database: `{}`.", db.display());
    let not_found = |what: String| {
        eprintln!("error: {what} not found in {}", db.display());
        ExitCode::from(1)
    };
    let failed = |e: coordinator::Error| {
        eprintln!("error: {e}");
        ExitCode::from(1)
    };
    let id = match target {
        Target::Campaign(campaign) => {
            return match campaign_found(store, &campaign).await {
                Ok(false) => not_found(format!(
                    "campaign `{}` (none of its jobs or fixed evaluations)",
                    campaign.name
                )),
                Ok(true) => {
                    match coordinator::report::campaign::write(store, &campaign, out, &origin).await
                    {
                        Ok(w) => {
                            for (f, e) in &w.failed {
                                eprintln!("{f}: {e}");
                            }
                            println!("{}", w.markdown.display());
                            ExitCode::SUCCESS
                        }
                        Err(e) => failed(e),
                    }
                }
                Err(e) => failed(e),
            };
        }
        Target::JobId(id) => match store.job(&id).await {
            Ok(Some(job)) => job.id,
            Ok(None) => return not_found(format!("job `{id}`")),
            Err(e) => return failed(e),
        },
        Target::JobFile(spec, name) => {
            let found = match spec.canonical_json() {
                Ok(c) => store.job_by_spec(&c).await,
                Err(e) => Err(e),
            };
            match found {
                Ok(Some(job)) => job.id,
                Ok(None) => return not_found(format!("job `{name}` (a job with its request)")),
                Err(e) => return failed(e),
            }
        }
    };
    match coordinator::report::write(store, None, &id, out, &origin).await {
        Ok(r) => {
            if r.spectrum.is_none() {
                eprintln!("(spectrum.png not drawn: no best point, or its spectrum is not stored)");
            }
            println!("{}", r.markdown.display());
            ExitCode::SUCCESS
        }
        Err(e) => failed(e),
    }
}

/// Whether the database holds anything of `campaign`: one of its jobs or one of its fixed
/// evaluations.
async fn campaign_found(store: &Store, campaign: &Campaign) -> coordinator::Result<bool> {
    for j in &campaign.jobs {
        if store
            .job_by_spec(&j.spec.canonical_json()?)
            .await?
            .is_some()
        {
            return Ok(true);
        }
    }
    let fixed = coordinator::campaign::fixed_responses(store, campaign).await?;
    Ok(fixed.iter().any(Option::is_some))
}
