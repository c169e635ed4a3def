//! The `worker` command: parses its arguments, builds the evaluator from the
//! run's spec (or the benchmark evaluator), and runs
//! seeker-client's worker loop until the run is over or SIGTERM/SIGINT
//! asks it to stop (then it finishes the jobs in hand and returns them).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::Parser;
use seeker_client::logging::LogFormat;
use seeker_client::shutdown::stop_signal;
use seeker_client::worker::{LeaseSize, WorkerOptions, run_worker_for_spec};
use seeker_model::job::{bench_identity, simulator_identity};
use seeker_model::spec::{bench_evaluator_from_spec, evaluator_from_spec};
use seeker_proto::token::load_token;
use seeker_proto::transport::ClientTls;

/// Leases candidate powertrains from a seeker, evaluates them and returns the
/// results.
#[derive(Debug, Parser)]
#[command(
    name = "worker",
    version,
    about,
    after_help = "Signals: SIGTERM or SIGINT (Ctrl-C) stops the worker within about a \
                  second: registering or waiting for an absent seeker, it leaves at once; \
                  with jobs in hand, it stops leasing, finishes them (about half a second of \
                  work with the adaptive lease; longer with a big --batch or evaluations \
                  slower than that) and returns their results, trying for at most 0.5 s \
                  more if the seeker does not answer.\n\
                  \n\
                  An absent seeker is retried with a backoff (0.1 s doubling to 5 s, or 1 s \
                  between rounds over several seekers) for --max-outage, 600 s by default, \
                  and then the worker gives up with an error.\n\
                  \n\
                  Exit status: 0 the run is over (finished or cancelled), or the worker was \
                  stopped by SIGTERM or SIGINT; 1 an error, said on standard error (an \
                  unreadable file, a refused token or TLS handshake, a run it cannot \
                  evaluate, a quarantine, a refusal of its evaluator by the run (a bench \
                  worker at a real run, or a build of other model code), the seeker absent \
                  for longer than --max-outage); \
                  2 a usage error.\n\
                  \n\
                  Example:\n  \
                  worker --seeker http://10.0.0.5:50051 --token-file ~/.seeker/token --threads 8"
)]
struct Cli {
    /// The seeker's gRPC address, e.g. http://10.0.0.5:50051 (https:// with
    /// --tls-ca). Give the run's owner and its standbys (comma-separated,
    /// or the flag repeated) and the worker follows the run to whichever
    /// owns it.
    #[arg(long, value_name = "URL", required = true, value_delimiter = ',')]
    seeker: Vec<String>,
    /// A file holding the shared token (else SEEKER_TOKEN is used, if set).
    #[arg(long, value_name = "FILE")]
    token_file: Option<PathBuf>,
    /// The PEM certificate of the CA that signed the seeker's TLS
    /// certificate, for an https:// seeker.
    #[arg(long, value_name = "FILE")]
    tls_ca: Option<PathBuf>,
    /// A PEM client certificate to present to a seeker that requires one
    /// (started with --tls-client-ca); needs --tls-key and --tls-ca.
    #[arg(long, value_name = "FILE", requires_all = ["tls_key", "tls_ca"])]
    tls_cert: Option<PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// Evaluation threads [default: the number of CPUs].
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// Jobs per lease, fixed [default: sized to the measured evaluation time,
    /// about one second of work for all threads, 2 x threads to 1000].
    #[arg(long, value_name = "N")]
    batch: Option<u32>,
    /// The name shown in `seeker status` [default: host:pid].
    #[arg(long)]
    name: Option<String>,
    /// Seconds the seeker may stay unreachable (retried with backoff)
    /// before the worker gives up with an error, 1 to 86400.
    #[arg(long, value_name = "SECONDS", default_value_t = seeker_client::worker::DEFAULT_MAX_OUTAGE.as_secs_f64())]
    max_outage: f64,
    /// Benchmark mode: evaluate with a trivially cheap function of the design
    /// instead of the simulator, to measure the coordinator's throughput.
    /// Only a run started with `seeker start --evaluator bench` admits it.
    #[arg(long)]
    bench_eval: bool,
    /// Log lines as `text`, or `json` (one object per line) for a log collector.
    #[arg(
        long,
        value_name = "FORMAT",
        default_value = "text",
        env = "SEEKER_LOG_FORMAT"
    )]
    log_format: LogFormat,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    seeker_client::logging::init(cli.log_format, "info");
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // The seeker's style: one line with its causes, no backtrace.
            seeker_client::logging::stderr_line(&seeker_client::logging::error_text(e.chain()));
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let threads = cli.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if threads == 0 {
        bail!("--threads must be at least 1");
    }
    let seekers: Vec<String> = cli
        .seeker
        .iter()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect();
    if seekers.is_empty() {
        bail!("--seeker names no address");
    }
    let mut opts = WorkerOptions::new(seekers[0].clone(), threads);
    opts.seeker_urls = seekers.clone();
    opts.token = load_token(cli.token_file.as_deref())?;
    let tls = ClientTls::from_files(
        cli.tls_ca.as_deref(),
        cli.tls_cert.as_deref(),
        cli.tls_key.as_deref(),
    )?;
    opts.tls_ca_pem = tls.ca_pem;
    opts.tls_identity = tls.identity;
    if let Some(batch) = cli.batch {
        if batch == 0 {
            bail!("--batch must be at least 1");
        }
        opts.lease_size = LeaseSize::Fixed(batch);
    }
    if let Some(name) = cli.name {
        opts.name = name;
    }
    if !(cli.max_outage.is_finite() && (1.0..=86_400.0).contains(&cli.max_outage)) {
        bail!(
            "--max-outage must be between 1 and 86400 seconds, not {}",
            cli.max_outage
        );
    }
    opts.max_outage = std::time::Duration::from_secs_f64(cli.max_outage);

    // The evaluation runs on the worker's own threads; the runtime only
    // carries the RPCs, so two runtime threads are plenty.
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let summary = runtime
        .block_on(async {
            // Inside the runtime, before any work starts (see seeker_client::shutdown::stop_signal).
            let stop = stop_signal();
            if cli.bench_eval {
                // BenchEval for a run without a space, every declared
                // metric of a space's run otherwise.
                // It declares itself a bench worker, which only a run
                // started with `--evaluator bench` admits.
                run_worker_for_spec(opts, bench_identity(), bench_evaluator_from_spec, stop).await
            } else {
                // The run's spec, handed out at registration, carries the
                // space and every file it names.
                run_worker_for_spec(opts, simulator_identity(), evaluator_from_spec, stop).await
            }
        })
        .with_context(|| format!("worker for {} stopped", seekers.join(", ")))?;
    seeker_client::logging::stderr_line(&format!(
        "worker: evaluated {}, failed {}, accepted {}, refused {}, skipped {}",
        summary.evaluated, summary.failed, summary.accepted, summary.refused, summary.skipped
    ));
    Ok(())
}
