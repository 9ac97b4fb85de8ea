//! `coordinator serve --listen ADDR --db FILE [--worker URL ...] [--register-allow CIDR ...]`.

use std::io::Write as _;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use coordinator::pool::admission::{default_register_allow, Cidr};
use coordinator::pool::PoolConfig;
use coordinator::{App, Config};

/// Arguments of `coordinator serve`.
#[derive(clap::Args)]
pub struct Args {
    /// Address to listen on (port 0: any free port; the bound address is printed).
    #[arg(long, default_value = "127.0.0.1:7070")]
    listen: String,
    /// SQLite database file (created if missing).
    #[arg(long, default_value = "coordinator.db")]
    db: PathBuf,
    /// A worker's base URL (repeatable); health-checked, never expires.
    #[arg(long = "worker", value_name = "URL")]
    workers: Vec<String>,
    /// A range registered workers' addresses must fall in (repeatable; the list replaces
    /// the default, loopback 127.0.0.0/8 and ::1 and the private ranges 10.0.0.0/8,
    /// 172.16.0.0/12, 192.168.0.0/16 and fc00::/7). A registration's host is resolved and
    /// every address checked; link-local, multicast, unspecified and broadcast addresses are
    /// refused whatever this says.
    #[arg(long = "register-allow", value_name = "CIDR")]
    register_allow: Vec<String>,
    /// Slots assumed for each --worker.
    #[arg(long, default_value_t = 1)]
    worker_slots: u32,
    /// Listen on a non-loopback address without PCO_TOKEN.
    #[arg(long)]
    insecure: bool,
    /// Seconds allowed for one evaluation on a worker, from sending it to its answer: the
    /// worker's own deadline (`--max-eval-s`, 600 s by default) plus time for the transfer,
    /// so that a worker's 504 `deadline_exceeded` arrives before this timeout fires.
    #[arg(long, default_value_t = 630.0)]
    eval_timeout: f64,
    /// Attempts per evaluation before its job fails.
    #[arg(long, default_value_t = 4)]
    attempts: u32,
    /// Seconds without heartbeat after which a registered worker leaves the pool.
    #[arg(long, default_value_t = 15.0)]
    worker_expiry: f64,
    /// Seconds between health checks of static and failed workers.
    #[arg(long, default_value_t = 2.0)]
    health_interval: f64,
    /// Searches running at once (more jobs wait queued).
    #[arg(long, default_value_t = 64)]
    max_running: usize,
    /// Do not fsync every commit (WAL synchronous=NORMAL instead of FULL): still durable
    /// against a killed process, about 0.4 ms less per evaluation; a power loss may lose
    /// the last evaluations, which a resume then simulates again (to the same bits).
    #[arg(long)]
    no_fsync: bool,
    /// Fraction of a registered (untrusted) worker's values checked by re-evaluation on
    /// another worker, bit for bit, besides those that would become a baseline, a best
    /// point or another job's cache answer (always checked); 1 checks every value.
    #[arg(long, default_value_t = coordinator::pool::DEFAULT_VERIFY_FRACTION)]
    verify_fraction: f64,
    /// Trust registered workers as if named with --worker (no checks): only for a
    /// cluster where the registration credential is held by the operator's machines alone.
    #[arg(long)]
    trust_registered: bool,
    #[command(flatten)]
    tls: net::tls::Flags,
}

fn seconds(name: &str, v: f64) -> Result<Duration, String> {
    Duration::try_from_secs_f64(v).map_err(|_| format!("--{name}: must be >= 0 seconds, got {v}"))
}

fn config(args: &Args) -> Result<(SocketAddr, Config), String> {
    let listen: SocketAddr = args
        .listen
        .replace("localhost:", "127.0.0.1:")
        .parse()
        .map_err(|e| format!("--listen: {e}: {:?}", args.listen))?;
    let token = super::env_token("PCO_TOKEN");
    let register_token = super::env_token("PCO_REGISTER_TOKEN");
    if register_token.is_some() && register_token == token {
        return Err(
            "PCO_REGISTER_TOKEN must differ from PCO_TOKEN: the registration \
                    credential grants nothing else"
                .to_owned(),
        );
    }
    if !listen.ip().is_loopback() && token.is_none() && !args.insecure {
        return Err(format!(
            "--listen {listen}: refusing a non-loopback address without PCO_TOKEN \
             (set PCO_TOKEN, or pass --insecure)"
        ));
    }
    if !(0.0..=1.0).contains(&args.verify_fraction) {
        return Err(format!(
            "--verify-fraction: must be within [0, 1], got {}",
            args.verify_fraction
        ));
    }
    // Checked here so that a bad file is a usage error (exit 2) naming the flag.
    let tls = args.tls.check().map_err(|e| e.to_string())?;
    let register_allow = if args.register_allow.is_empty() {
        default_register_allow()
    } else {
        args.register_allow
            .iter()
            .map(|c| {
                c.parse::<Cidr>()
                    .map_err(|e| format!("--register-allow: {e}"))
            })
            .collect::<Result<_, _>>()?
    };
    Ok((
        listen,
        Config {
            db: args.db.clone(),
            workers: args.workers.clone(),
            static_slots: args.worker_slots.max(1),
            token,
            register_token,
            pool: PoolConfig {
                eval_timeout: seconds("eval-timeout", args.eval_timeout)?,
                max_attempts: args.attempts.max(1),
                worker_expiry: seconds("worker-expiry", args.worker_expiry)?,
                health_interval: seconds("health-interval", args.health_interval)?,
                worker_token: super::env_token("PCO_WORKER_TOKEN"),
                ca_cert: args.tls.ca_cert.clone(),
                verify_fraction: args.verify_fraction,
                trust_registered: args.trust_registered,
            },
            tls,
            max_running: args.max_running.max(1),
            synchronous_full: !args.no_fsync,
            register_allow,
            ..Config::default()
        },
    ))
}

/// Runs `coordinator serve`.
pub async fn run(args: Args) -> ExitCode {
    super::init_logging("info");
    let (listen, config) = match config(&args) {
        Ok(c) => c,
        Err(e) => return super::fail(&e),
    };
    let listener = match tokio::net::TcpListener::bind(listen).await {
        Ok(l) => l,
        Err(e) => return super::fail(&format!("--listen {listen}: {e}")),
    };
    let app = match App::start(config).await {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let addr = match listener.local_addr() {
        Ok(a) => a,
        Err(e) => return super::fail(&format!("--listen: {e}")),
    };
    println!("listening on {}://{addr}", args.tls.scheme());
    let _ = std::io::stdout().flush();
    match coordinator::serve(listener, app, super::shutdown_signal()).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
