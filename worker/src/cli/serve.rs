//! `worker serve --listen ADDR --slots N ...`: the evaluation service (`worker::service`).
//!
//! Prints one line on stdout once bound, `listening on http://ADDR` (`https` with
//! `--tls-cert`; with the real port when
//! `--listen` asks for port 0), and logs to stderr (`RUST_LOG`, default `info`). Exits 0
//! after a graceful shutdown on SIGTERM or Ctrl-C, 2 on bad arguments (including a
//! non-loopback address without a token and without `--insecure`), 1 if serving fails.

use std::io::{IsTerminal as _, Write as _};
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use worker::service::{self, ServiceConfig};

/// Arguments of `worker serve`.
#[derive(clap::Args)]
pub struct Args {
    /// Address to listen on; port 0 picks a free port.
    #[arg(long, default_value = "127.0.0.1:8081")]
    listen: String,
    /// Evaluations run at once; beyond them the worker answers 503 with Retry-After
    /// [default: the number of cores, each slot on one thread: on the reduced cell a second
    /// thread shortens one evaluation by little, while a second slot doubles throughput].
    #[arg(long)]
    slots: Option<usize>,
    /// Threads per slot [default: all cores / slots].
    #[arg(long)]
    threads_per_slot: Option<usize>,
    /// File holding the bearer token required on /v1/* [default: $PCO_WORKER_TOKEN].
    #[arg(long)]
    token_file: Option<PathBuf>,
    /// Allow a non-loopback listen address without a token.
    #[arg(long)]
    insecure: bool,
    /// Largest column accepted, in particles 4 K^2 N [default: 100000].
    #[arg(long)]
    max_particles: Option<usize>,
    /// Most time steps one evaluation may plan [default: 5000000].
    #[arg(long)]
    max_steps: Option<usize>,
    /// Most work one evaluation may plan, in simulated contacts x time steps
    /// [default: 10000000000].
    #[arg(long)]
    max_work: Option<u64>,
    /// Most memory one evaluation may need at its peak, MiB [default: 2048].
    #[arg(long)]
    max_memory_mb: Option<u64>,
    /// Deadline of one evaluation, seconds from taking its slot; past it the evaluation is
    /// stopped (within a fraction of a second) and answered 504 [default: 600].
    #[arg(long)]
    max_eval_s: Option<f64>,
    /// Largest request body, bytes [default: 1048576].
    #[arg(long)]
    max_body_bytes: Option<usize>,
    /// Memory for prepared columns, MiB [default: 512].
    #[arg(long)]
    cache_mb: Option<usize>,
    /// Coordinator to register with (POST URL/v1/workers), repeated as a heartbeat;
    /// sends $PCO_REGISTER_TOKEN as its bearer token when set.
    #[arg(long)]
    coordinator: Option<String>,
    /// URL the coordinator should use for this worker [default: http://BOUND_ADDRESS, https
    /// with --tls-cert]. The coordinator presents the bearer derived from the token for it.
    #[arg(long)]
    advertise_url: Option<String>,
    /// Another URL this worker is reached at (repeatable): behind a proxy or NAT, or the
    /// exact URL an operator names with `coordinator serve --worker URL`. The bearer derived
    /// from the token for each is accepted, as for --advertise-url and the bound address.
    #[arg(long = "public-url", value_name = "URL")]
    public_urls: Vec<String>,
    /// Heartbeat period, seconds [default: 5].
    #[arg(long)]
    heartbeat_s: Option<f64>,
    /// How long shutdown waits for in-flight evaluations, seconds [default: 60].
    #[arg(long)]
    shutdown_timeout_s: Option<f64>,
    #[command(flatten)]
    tls: net::tls::Flags,
}

/// The token: `--token-file` (trimmed, must not be empty), else `PCO_WORKER_TOKEN` when set
/// and not empty.
fn token(args: &Args) -> Result<Option<String>, String> {
    if let Some(path) = &args.token_file {
        let t = std::fs::read_to_string(path)
            .map_err(|e| format!("--token-file {}: {e}", path.display()))?;
        let t = t.trim();
        if t.is_empty() {
            return Err(format!(
                "--token-file {}: the file is empty",
                path.display()
            ));
        }
        return Ok(Some(t.to_owned()));
    }
    Ok(std::env::var("PCO_WORKER_TOKEN")
        .ok()
        .map(|t| t.trim().to_owned())
        .filter(|t| !t.is_empty()))
}

fn seconds(flag: &str, v: Option<f64>, default: Duration) -> Result<Duration, String> {
    match v {
        None => Ok(default),
        Some(s) => Duration::try_from_secs_f64(s)
            .map_err(|_| format!("{flag}: must be a finite number of seconds >= 0, got {s}")),
    }
}

fn config(args: &Args, token: Option<String>) -> Result<ServiceConfig, String> {
    let d = ServiceConfig::default();
    let cache_bytes = match args.cache_mb {
        None => d.cache_bytes,
        Some(mb) => mb
            .checked_mul(1 << 20)
            .ok_or_else(|| format!("--cache-mb: {mb} is too large"))?,
    };
    let max_memory_bytes = match args.max_memory_mb {
        None => d.max_memory_bytes,
        Some(mb) => mb
            .checked_mul(1 << 20)
            .ok_or_else(|| format!("--max-memory-mb: {mb} is too large"))?,
    };
    let max_eval = seconds("--max-eval-s", args.max_eval_s, d.max_eval)?;
    if max_eval.is_zero() {
        return Err("--max-eval-s: must be > 0".into());
    }
    // Checked here so that a bad file is a usage error (exit 2) naming the flag.
    let tls = args.tls.check().map_err(|e| e.to_string())?;
    if let Some(c) = &args.coordinator {
        if !(c.starts_with("http://") || c.starts_with("https://")) {
            return Err(format!(
                "--coordinator: must be an http:// or https:// URL, got {c:?}"
            ));
        }
    }
    for (flag, url) in args
        .advertise_url
        .iter()
        .map(|u| ("--advertise-url", u))
        .chain(args.public_urls.iter().map(|u| ("--public-url", u)))
    {
        net::credential::normalise_url(url).map_err(|e| format!("{flag}: {e}"))?;
    }
    Ok(ServiceConfig {
        slots: args
            .slots
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(d.slots, |c| c.get())),
        threads_per_slot: args.threads_per_slot,
        token,
        max_body_bytes: args.max_body_bytes.unwrap_or(d.max_body_bytes),
        max_particles: args.max_particles.unwrap_or(d.max_particles),
        max_steps: args.max_steps.unwrap_or(d.max_steps),
        max_work: args.max_work.unwrap_or(d.max_work),
        max_memory_bytes,
        max_eval,
        cache_bytes,
        shutdown_timeout: seconds(
            "--shutdown-timeout-s",
            args.shutdown_timeout_s,
            d.shutdown_timeout,
        )?,
        coordinator: args.coordinator.clone(),
        advertise_url: args.advertise_url.clone(),
        public_urls: args.public_urls.clone(),
        heartbeat: seconds("--heartbeat-s", args.heartbeat_s, d.heartbeat)?,
        tls,
        ca_cert: args.tls.ca_cert.clone(),
    })
}

/// Resolves and checks the listen address (before anything binds).
fn listen_address(args: &Args, has_token: bool) -> Result<SocketAddr, String> {
    let addr = args
        .listen
        .to_socket_addrs()
        .map_err(|e| format!("--listen {}: {e}", args.listen))?
        .next()
        .ok_or_else(|| format!("--listen {}: resolves to no address", args.listen))?;
    if !addr.ip().is_loopback() && !has_token && !args.insecure {
        return Err(format!(
            "refusing to listen on non-loopback address {addr} without a token: set \
             PCO_WORKER_TOKEN or --token-file, or pass --insecure to serve without auth"
        ));
    }
    Ok(addr)
}

fn init_logs() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .try_init();
}

/// Runs `worker serve`.
pub fn run(args: Args) -> ExitCode {
    init_logs();
    let token = match token(&args) {
        Ok(t) => t,
        Err(e) => return super::fail(&e),
    };
    let addr = match listen_address(&args, token.is_some()) {
        Ok(a) => a,
        Err(e) => return super::fail(&e),
    };
    if !addr.ip().is_loopback() && token.is_none() {
        tracing::warn!(%addr, "--insecure: serving without a token on a non-loopback address");
    }
    let config = match config(&args, token) {
        Ok(c) => c,
        Err(e) => return super::fail(&e),
    };
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: tokio runtime: {e}");
            return ExitCode::from(1);
        }
    };
    let result = runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .map_err(|e| format!("cannot listen on {addr}: {e}"))?;
        let bound = listener
            .local_addr()
            .map_err(|e| format!("listener address: {e}"))?;
        let mut out = std::io::stdout().lock();
        let scheme = if config.tls.is_some() {
            "https"
        } else {
            "http"
        };
        let _ = writeln!(out, "listening on {scheme}://{bound}");
        let _ = out.flush();
        drop(out);
        service::run(listener, config, worker::service::shutdown_signal())
            .await
            .map_err(|e| format!("serve: {e}"))
    });
    // Simulations still running past the shutdown timeout were cancelled by `service::run`
    // and stop within a fraction of a second; do not wait for them.
    runtime.shutdown_background();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
