//! `coordinator report CAMPAIGN.toml|JOB.toml|JOB.json --db FILE --out DIR`: the Markdown +
//! PNG report of what the database holds for a campaign (or one job), no worker needed
//! (fixed evaluations are those stored for the campaign of the file's name).
//! A job file is reported as a one-job campaign, plus the folder `coordinator run` writes
//! for it (`result.json`, `evaluations.csv`, `spectrum.png`).

use std::path::PathBuf;
use std::process::ExitCode;

use coordinator::campaign::Campaign;
use coordinator::spec::JobSpec;
use coordinator::store::Store;

/// Arguments of `coordinator report`.
#[derive(clap::Args)]
pub struct Args {
    /// A campaign TOML, or one job (JSON or TOML).
    input: PathBuf,
    /// The SQLite database the run used.
    #[arg(long)]
    db: PathBuf,
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
}

fn read(args: &Args) -> Result<(Campaign, bool), String> {
    let text = std::fs::read_to_string(&args.input)
        .map_err(|e| format!("{}: cannot read: {e}", args.input.display()))?;
    let is_toml = args
        .input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    if is_toml && coordinator::campaign::is_campaign(&text) {
        return Campaign::read(&args.input)
            .map(|c| (c, false))
            .map_err(|e| e.to_string());
    }
    let request: proto::JobRequest = if is_toml {
        toml::from_str(&text).map_err(|e| format!("{}: {e}", args.input.display()))?
    } else {
        coordinator::api::parse_json(text.as_bytes())
            .map_err(|e| format!("{}: {e}", args.input.display()))?
    };
    let spec = JobSpec::new(request).map_err(|e| format!("{}: {e}", args.input.display()))?;
    let id = spec
        .request
        .name
        .clone()
        .unwrap_or_else(|| "job".to_string());
    Ok((Campaign::single(id, spec), true))
}

/// Runs `coordinator report`.
pub async fn run(args: Args) -> ExitCode {
    super::init_logging("warn");
    let (campaign, single) = match read(&args) {
        Ok(c) => c,
        Err(e) => return super::fail(&e),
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
    let mut code = ExitCode::SUCCESS;
    let origin = format!("Database: `{}`.", args.db.display());
    match coordinator::report::campaign::write(&store, &campaign, &args.out, &origin).await {
        Ok(w) => {
            for (f, e) in &w.failed {
                eprintln!("{f}: {e}");
            }
            println!("{}", w.markdown.display());
        }
        Err(e) => {
            eprintln!("error: {e}");
            code = ExitCode::from(1);
        }
    }
    if single {
        let canonical = campaign.jobs[0].spec.canonical_json();
        let found = match canonical {
            Ok(c) => store.job_by_spec(&c).await,
            Err(e) => Err(e),
        };
        match found {
            Ok(Some(job)) => {
                if let Err(e) = coordinator::report::write(&store, None, &job.id, &args.out).await {
                    eprintln!("error: {e}");
                    code = ExitCode::from(1);
                }
            }
            Ok(None) => eprintln!("the job is not in {}", args.db.display()),
            Err(e) => {
                eprintln!("error: {e}");
                code = ExitCode::from(1);
            }
        }
    }
    store.close().await;
    code
}
