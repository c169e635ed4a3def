//! The `seeker` command: parses arguments into a validated config and calls
//! the library.

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use seeker::cycle_cmd::{self, CycleArgs};
use seeker::filter_cmd::{self, FilterArgs};
use seeker::results::RunSource;
use seeker::run::{Progress, StartConfig};
use seeker::terrain_cmd::{self, TerrainArgs};
use seeker_client::health::{Health, HealthError};
use seeker_client::logging::LogFormat;
use seeker_model::design::PowertrainKind;
use seeker_model::simulate::{SimulateConfig, TestSpec, simulate};
use seeker_proto::token::load_token;
use seeker_proto::transport::{ClientTls, ServerTls};
use sim_core::spec::ControllerKind;

/// Design-space exploration of heavy-duty truck powertrains.
#[derive(Debug, Parser)]
#[command(
    name = "seeker",
    version,
    about,
    after_help = "Exit status: 0 done (for `start`, every job settled, even when Ctrl-C or \
                  SIGTERM came at the end); 1 an error; 2 a usage error; 3 `start` stopped \
                  (Ctrl-C or SIGTERM) before the run finished, resumable with the same command; \
                  4 and 5 `health`: not serving, unreachable (see `seeker health --help`); \
                  6 `start`: the run was cancelled (a Cancel call) and stays cancelled."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Log lines as `text`, or `json` (one object per line) for a log
    /// collector; with `json`, `start` logs its progress as events too.
    #[arg(
        long,
        global = true,
        value_name = "FORMAT",
        default_value = "text",
        env = "SEEKER_LOG_FORMAT"
    )]
    log_format: LogFormat,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a design space: enumerate it into the job table, evaluate every
    /// candidate on local (and remote) workers, keep the Pareto-optimal ones.
    #[command(
        after_help = "Example: the paper's 405-candidate study on every core, the viewer at \
                            http://127.0.0.1:8080/ while it runs:\n  \
                            seeker start --space examples/fmtv-space.toml"
    )]
    Start(StartArgs),
    /// Counts by state, survivors and workers of a run: live from a running
    /// seeker (with its rate), or from the run's database.
    #[command(
        after_help = "Examples:\n  seeker status --space examples/fmtv-space.toml\n  \
                            seeker status --seeker http://127.0.0.1:50051 --json"
    )]
    Status(StatusArgs),
    /// The surviving designs of a finished or running run.
    #[command(after_help = "Example:\n  seeker survivors --space examples/fmtv-space.toml")]
    Survivors(SurvivorsArgs),
    /// A run's survivors, or with --all every result, as CSV or JSON for
    /// pandas or a spreadsheet.
    #[command(
        after_help = "Example: every result of the study, for a spreadsheet:\n  \
                            seeker export --space examples/fmtv-space.toml --all > results.csv"
    )]
    Export(ExportArgs),
    /// Serve the viewer of a run's survivors.
    #[command(
        after_help = "Example: the study's survivors on another port, the address printed:\n  \
                            seeker view --space examples/fmtv-space.toml --http 127.0.0.1:0"
    )]
    View(ViewArgs),
    /// Put a run's failed jobs back in the queue, on its database: a
    /// running seeker leases them again, a finished run's `seeker start`
    /// (the same command) evaluates them.
    #[command(after_help = "Example:\n  seeker retry-failed --space examples/fmtv-space.toml")]
    RetryFailed(RetryFailedArgs),
    /// Ask a running seeker whether it serves (standard gRPC health
    /// checking, grpc.health.v1): the probe of compose, Kubernetes and Slurm.
    #[command(
        after_help = "Exit status: 0 serving; 1 an error (an unreadable TLS file, a bad \
                            address or --timeout); 2 a usage error; 4 the seeker answered but \
                            is not serving; 5 no answer (unreachable, refused TLS handshake, \
                            or no answer within --timeout).\n\nExample:\n  \
                            seeker health --seeker http://127.0.0.1:50051"
    )]
    Health(HealthArgs),
    /// Simulate one design on a driving cycle or an acceleration test.
    #[command(
        after_help = "Examples: the paper's hybrid on the UDDS truck cycle, then its 0-50 mph \
                            test on a 10 % grade:\n  \
                            seeker simulate --vehicle examples/fmtv.toml --powertrain series \
                            --cycle data/cycles/uddshdv.csv\n  \
                            seeker simulate --vehicle examples/fmtv.toml --powertrain series \
                            --test accel --grade-pct 10"
    )]
    Simulate(SimulateArgs),
    /// Keep the Pareto-optimal (non-dominated) rows of a CSV of candidates.
    #[command(
        after_help = "Example: the front of two of the study's criteria, from its results \
                            (seeker export --space examples/fmtv-space.toml --all > results.csv):\n  \
                            seeker filter --input results.csv --criteria \
                            on_road.equivalent_fuel_gal_per_100mi:min,accel.time_0_30mph_s:min"
    )]
    Filter(FilterArgs),
    /// Bekker terramechanics of one wheel or track on a soil: sinkage,
    /// resistances, thrust, drawbar pull and whether it is immobilized.
    #[command(
        after_help = "Example: a 20 kN wheel 1.1 m across and 0.4 m wide on a heavy clay (Wong's table):\n  \
                            seeker terrain --soil heavy_clay_25 --wheel-load-n 20000 --diameter-m 1.1 \
                            --width-m 0.4"
    )]
    Terrain(TerrainArgs),
    /// Build a driving cycle from a mission profile within the truck's
    /// attainable speed and acceleration on each terrain.
    #[command(
        after_help = "Example: a half-hour linear-mode cycle of the example mission:\n  \
                            seeker cycle --vehicle examples/fmtv.toml --mission examples/mission.toml \
                            --duration-s 1800 --kind linear --out cycle.csv"
    )]
    Cycle(CycleArgs),
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum PowertrainArg {
    Conventional,
    Series,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ControllerArg {
    Ecms,
    Thermostat,
    /// The dynamic-programming optimum of the cycle (series hybrid on a
    /// driving cycle only): the reference the controllers are judged by.
    Dp,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum EvaluatorArg {
    /// The simulator.
    #[value(name = "sim-core")]
    SimCore,
    /// Every metric invented from a hash of the design, without simulating.
    Bench,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum TestArg {
    /// Full power from rest: top speed, 0-30 and 0-50 mph, distance in 10 s.
    Accel,
}

#[derive(Debug, clap::Args)]
struct SimulateArgs {
    /// Vehicle file (TOML), e.g. examples/fmtv.toml.
    #[arg(long)]
    vehicle: PathBuf,
    /// The stock truck, or the series hybrid the vehicle file describes.
    #[arg(long, value_enum)]
    powertrain: PowertrainArg,
    /// Driving cycle CSV: time_s,speed_mps,grade_pct[,terrain].
    #[arg(long, conflicts_with = "test", required_unless_present = "test")]
    cycle: Option<PathBuf>,
    /// Run an acceleration test instead of a cycle.
    #[arg(long, value_enum)]
    test: Option<TestArg>,
    /// Grade of the acceleration test, percent.
    #[arg(long, default_value_t = 0.0, requires = "test")]
    grade_pct: f64,
    /// Terrain of the acceleration test, and of a cycle without a terrain
    /// column: hard_road, secondary_gravel, secondary_dirt, secondary_mud,
    /// level_cross_country or hilly_cross_country (the paper's Table 1).
    #[arg(long, default_value = "hard_road")]
    terrain: String,
    /// Design variables, name=value,... (axle_ratio, engine_hp, generator_kw,
    /// storage_type, storage_parallel, storage_series, cell_resistance_ohm,
    /// motor_peak_torque_nm, payload_kg; `--help` gives units and ranges).
    #[arg(long, long_help = design_help())]
    design: Option<String>,
    /// Tire pressure, kPa, instead of the vehicle file's (central tire
    /// inflation), as `seeker cycle --inflation-kpa` built a cycle with.
    #[arg(long)]
    inflation_kpa: Option<f64>,
    /// The hybrid's energy management.
    #[arg(long, value_enum, default_value = "ecms")]
    controller: ControllerArg,
    /// Grid points of stored energy across the SOE window for
    /// `--controller dp`.
    #[arg(long, default_value_t = sim_core::optimal::DpGrid::DEFAULT.soe_points)]
    dp_soe_points: usize,
    /// Write the per-step time series to this CSV.
    #[arg(long, requires = "cycle")]
    trace: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

impl SimulateArgs {
    fn into_config(self) -> anyhow::Result<SimulateConfig> {
        if !self.grade_pct.is_finite() {
            anyhow::bail!(
                "--grade-pct must be a finite number, got {}",
                self.grade_pct
            );
        }
        let test = match (self.cycle, self.test) {
            (Some(path), None) => TestSpec::Cycle(path),
            (None, Some(TestArg::Accel)) => TestSpec::Accel {
                grade_pct: self.grade_pct,
            },
            _ => anyhow::bail!("give either --cycle FILE or --test accel"),
        };
        let optimal = match self.controller {
            ControllerArg::Dp => {
                let (lo, hi) = (
                    sim_core::optimal::DpGrid::MIN_POINTS,
                    sim_core::optimal::DpGrid::MAX_POINTS,
                );
                if !(lo..=hi).contains(&self.dp_soe_points) {
                    anyhow::bail!(
                        "--dp-soe-points must be between {lo} and {hi}, got {}",
                        self.dp_soe_points
                    );
                }
                if matches!(self.powertrain, PowertrainArg::Conventional) {
                    anyhow::bail!("--controller dp needs --powertrain series");
                }
                if !matches!(test, TestSpec::Cycle(_)) {
                    anyhow::bail!("--controller dp needs --cycle");
                }
                Some(sim_core::optimal::DpGrid {
                    soe_points: self.dp_soe_points,
                })
            }
            _ => None,
        };
        Ok(SimulateConfig {
            vehicle: self.vehicle,
            powertrain: match self.powertrain {
                PowertrainArg::Conventional => PowertrainKind::Conventional,
                PowertrainArg::Series => PowertrainKind::Series,
            },
            test,
            terrain: self.terrain,
            design: seeker_model::design::parse_assignments(self.design.as_deref().unwrap_or(""))?,
            inflation_pressure_pa: match self.inflation_kpa {
                Some(kpa) => Some(
                    seeker_model::ranges::inflation_pressure_pa(kpa).map_err(anyhow::Error::msg)?,
                ),
                None => None,
            },
            controller: match self.controller {
                ControllerArg::Ecms | ControllerArg::Dp => ControllerKind::Ecms,
                ControllerArg::Thermostat => ControllerKind::Thermostat,
            },
            optimal,
            trace: self.trace,
            json: self.json,
        })
    }
}

/// How a command that calls a seeker speaks TLS to it.
#[derive(Debug, clap::Args)]
struct ClientTlsArgs {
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
}

impl ClientTlsArgs {
    fn load(&self) -> anyhow::Result<ClientTls> {
        Ok(ClientTls::from_files(
            self.tls_ca.as_deref(),
            self.tls_cert.as_deref(),
            self.tls_key.as_deref(),
        )?)
    }
}

/// Where a read command finds its run.
#[derive(Debug, clap::Args)]
#[group(required = true, multiple = false)]
struct SourceArgs {
    /// The space file: reads its default database beside it.
    #[arg(long)]
    space: Option<PathBuf>,
    /// A database URL: sqlite://PATH or postgres://USER@HOST:PORT/DB.
    #[arg(long)]
    db: Option<String>,
    /// A running seeker's gRPC address, e.g. http://127.0.0.1:50051.
    #[arg(long)]
    seeker: Option<String>,
}

impl SourceArgs {
    fn into_source(
        self,
        token_file: Option<&std::path::Path>,
        tls: &ClientTlsArgs,
    ) -> anyhow::Result<RunSource> {
        if self.seeker.is_none() && tls.tls_ca.is_some() {
            anyhow::bail!("--tls-ca is for a seeker: give it with --seeker https://...");
        }
        Ok(match (self.space, self.db, self.seeker) {
            (Some(p), None, None) => RunSource::Space(p),
            (None, Some(u), None) => RunSource::Db(u),
            (None, None, Some(url)) => RunSource::Seeker {
                url,
                token: load_token(token_file)?,
                tls: tls.load()?,
            },
            _ => anyhow::bail!("give one of --space, --db or --seeker"),
        })
    }
}

#[derive(Debug, clap::Args)]
struct StartArgs {
    /// The design space, e.g. examples/fmtv-space.toml.
    #[arg(long)]
    space: PathBuf,
    /// The job table [default: a SQLite file beside the space]; or postgres://...
    #[arg(long)]
    db: Option<String>,
    /// gRPC address for workers and `seeker status`; port 0 takes any
    /// free port (the address is printed).
    #[arg(long, default_value = "127.0.0.1:50051")]
    listen: std::net::SocketAddr,
    /// Serve gRPC over TLS with this PEM certificate (chain); needs
    /// --tls-key. Clients then dial https:// with --tls-ca. Local workers
    /// cannot run beside TLS: --local-workers defaults to 0.
    #[arg(long, value_name = "FILE", requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// Mutual TLS: require every client (workers, status, health) to
    /// present a certificate signed by this PEM CA (their --tls-cert).
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    tls_client_ca: Option<PathBuf>,
    /// HTTP address of the viewer (and /metrics) while the run goes on;
    /// port 0 takes any free port (the address is printed).
    #[arg(long, default_value = "127.0.0.1:8080")]
    http: std::net::SocketAddr,
    /// Workers in this process, as evaluation threads of one local worker
    /// [default: every core, or 0 with --tls-cert]; 0 serves remote workers
    /// only.
    #[arg(long)]
    local_workers: Option<usize>,
    /// A file holding the shared token workers and clients must send (else SEEKER_TOKEN).
    #[arg(long)]
    token_file: Option<PathBuf>,
    /// Serve a non-loopback --listen or --http without a token.
    #[arg(long)]
    insecure_no_token: bool,
    /// Serve /metrics without the token even when one is set (it tells the
    /// run's job counts, workers and archive size); by default a scraper
    /// sends the token as a bearer token.
    #[arg(long)]
    metrics_without_token: bool,
    /// What evaluates the candidates: `sim-core`, the simulator, or
    /// `bench`, which invents every metric without simulating (for
    /// benchmarks of the seeker itself). A run admits only workers of its
    /// own evaluator: `worker --bench-eval` joins only a bench run.
    #[arg(long, value_enum, default_value_t = EvaluatorArg::SimCore)]
    evaluator: EvaluatorArg,
    /// No progress line.
    #[arg(long)]
    quiet: bool,
    /// Seconds a lease lasts without a heartbeat before its jobs go back to
    /// the queue (workers heartbeat every third of it).
    #[arg(long, value_name = "SECONDS", default_value_t = 30.0, value_parser = lease_ttl_s)]
    lease_ttl: f64,
    /// The share of results evaluated a second time by another worker, to
    /// catch a worker that computes the wrong thing (0 to 1; 0 checks only
    /// what `--check-front` asks). The two results must agree bit for bit.
    #[arg(long, value_name = "SHARE", default_value_t = 0.01, value_parser = check_share)]
    spot_checks: f64,
    /// Whether every result that enters the surviving set is checked too
    /// (`on` or `off`).
    #[arg(long, value_name = "ON|OFF", default_value = "on", value_parser = on_off, action = clap::ArgAction::Set)]
    check_front: bool,
    /// Wait as a standby while another seeker owns the run (serving health
    /// as NOT_SERVING), and take the run over when its owner's lease
    /// lapses; without it such a start is refused.
    #[arg(long)]
    standby: bool,
    /// Seconds the run's ownership lasts without a renewal (the owner
    /// renews it four times within): a standby takes a dead owner's run
    /// over within about this long.
    #[arg(
        long,
        value_name = "SECONDS",
        default_value_t = seeker::run::DEFAULT_OWNER_LEASE.as_secs_f64(),
        value_parser = owner_lease_s
    )]
    owner_lease: f64,
    /// The most candidates a space may have; a bigger one is refused before
    /// anything is written.
    #[arg(long, value_name = "N", default_value_t = seeker::run::DEFAULT_MAX_CANDIDATES)]
    max_candidates: u64,
}

#[derive(Debug, clap::Args)]
struct StatusArgs {
    /// The space file: reads the run from its default database beside it.
    #[arg(long, conflicts_with_all = ["db", "seeker"])]
    space: Option<PathBuf>,
    /// A database URL: sqlite://PATH or postgres://USER@HOST:PORT/DB.
    #[arg(long, conflicts_with = "seeker")]
    db: Option<String>,
    /// A running seeker's gRPC address [default: http://127.0.0.1:50051
    /// when neither --space nor --db is given, https://localhost:50051
    /// with --tls-ca]. Several (comma-separated or repeated), as given to
    /// workers: the run's owner among them is asked, and named.
    #[arg(long, value_name = "URL", value_delimiter = ',')]
    seeker: Vec<String>,
    /// A file holding the token the seeker requires (else SEEKER_TOKEN).
    #[arg(long)]
    token_file: Option<PathBuf>,
    #[command(flatten)]
    tls: ClientTlsArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, clap::Args)]
#[group(required = true, multiple = false)]
struct RetryFailedArgs {
    /// The space file: the run in its default database beside it.
    #[arg(long)]
    space: Option<PathBuf>,
    /// A database URL: sqlite://PATH or postgres://USER@HOST:PORT/DB.
    #[arg(long)]
    db: Option<String>,
}

#[derive(Debug, clap::Args)]
struct HealthArgs {
    /// The seeker's gRPC address: host:port (https:// when --tls-ca is
    /// given, else http://), or a URL. Also `--seeker`, as the other
    /// commands call it.
    #[arg(
        long,
        alias = "seeker",
        value_name = "URL",
        default_value = "127.0.0.1:50051"
    )]
    addr: String,
    /// Seconds the connection and the check may take together.
    #[arg(long, value_name = "SECONDS", default_value_t = 5.0, value_parser = timeout_s)]
    timeout: f64,
    #[command(flatten)]
    tls: ClientTlsArgs,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Format {
    Table,
    Csv,
    Json,
}

#[derive(Debug, clap::Args)]
struct SurvivorsArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// `table` for a terminal, `csv` or `json` for other programs.
    #[arg(long, value_enum, default_value = "table")]
    format: Format,
    /// In the table, every metric as well as the design variables and the
    /// run's criteria (CSV and JSON always carry every metric).
    #[arg(long)]
    all_columns: bool,
    /// A file holding the token the seeker requires (else SEEKER_TOKEN).
    #[arg(long)]
    token_file: Option<PathBuf>,
    #[command(flatten)]
    tls: ClientTlsArgs,
}

#[derive(Debug, clap::Args)]
struct ExportArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Every result, not only the survivors.
    #[arg(long)]
    all: bool,
    /// `csv` or `json` (or an aligned `table` of every column).
    #[arg(long, value_enum, default_value = "csv")]
    format: Format,
    /// A file holding the token the seeker requires (else SEEKER_TOKEN).
    #[arg(long)]
    token_file: Option<PathBuf>,
    #[command(flatten)]
    tls: ClientTlsArgs,
}

#[derive(Debug, clap::Args)]
struct ViewArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// The HTTP address to serve the page on, as `start --http`; port 0
    /// takes any free port (the address is printed). Also `--listen`.
    #[arg(long = "http", alias = "listen", default_value = "127.0.0.1:8080")]
    listen: std::net::SocketAddr,
    /// The token the page asks for (else SEEKER_TOKEN); with --seeker, also the one sent to it.
    #[arg(long)]
    token_file: Option<PathBuf>,
    #[command(flatten)]
    tls: ClientTlsArgs,
}

/// `simulate --design`'s long help: every design variable with its unit
/// and the range a value is checked against, from the one table of them.
fn design_help() -> String {
    let vars: Vec<String> = seeker_model::design::VARIABLES
        .iter()
        .map(|v| {
            if v.textual {
                format!("{}: {}", v.name, v.description)
            } else {
                let unit = if v.unit == "-" {
                    String::new()
                } else {
                    format!(" {}", v.unit)
                };
                format!(
                    "{}: {}, {} to {}{unit}",
                    v.name, v.description, v.min, v.max
                )
            }
        })
        .collect();
    format!(
        "Design variables, name=value,...: {}. Example: --design axle_ratio=9.8,storage_type=nimh",
        vars.join("; ")
    )
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?)
}

/// Writes to standard output. Unlike `print!`, a reader that went away (a
/// pipe into `head`) is an error `main` ends on quietly, not a panic.
fn out(text: &str) -> anyhow::Result<()> {
    let mut stdout = std::io::stdout().lock();
    stdout.write_all(text.as_bytes())?;
    stdout.flush()?;
    Ok(())
}

/// Writes the rows `which` of a run to standard output as `format`, a page
/// at a time; a table shows the design variables and `columns` (every
/// metric when `columns` is empty).
fn print_rows(
    rt: &tokio::runtime::Runtime,
    source: &seeker::results::RunSource,
    which: seeker::export::Which,
    format: Format,
    columns: &[String],
) -> anyhow::Result<()> {
    let format = match format {
        Format::Table => seeker::export::Format::Table,
        Format::Csv => seeker::export::Format::Csv,
        Format::Json => seeker::export::Format::Json,
    };
    let mut stdout = std::io::BufWriter::new(std::io::stdout().lock());
    rt.block_on(seeker::export::write_rows(
        source,
        which,
        format,
        columns,
        &mut stdout,
    ))?;
    Ok(())
}

/// What `seeker start` prints at the end: the counts and where to look
/// next, naming the run the way the user did, as commands that run as
/// printed: after `cargo run` nothing is on `PATH`, so they then go through
/// cargo too.
fn start_summary(
    summary: &seeker::run::RunSummary,
    space: &std::path::Path,
    db: Option<&str>,
) -> String {
    let source = match db {
        Some(url) => format!("--db {url}"),
        None => format!("--space {}", space.display()),
    };
    let seeker = seeker_command(std::env::var_os("CARGO").is_some());
    let next = [
        (
            format!("{seeker} survivors {source}"),
            "the Pareto-optimal designs",
        ),
        (
            format!("{seeker} view {source}"),
            "explore them in a browser",
        ),
        (
            format!("{seeker} export --all {source} > r.csv"),
            "every result as CSV",
        ),
    ];
    let width = next.iter().map(|(c, _)| c.len()).max().unwrap_or(0);
    // A guided search's counts are of what it proposed: said as such,
    // with the space they came from.
    let searched = summary.search.as_ref().map_or(String::new(), |s| {
        format!(
            "a guided search ({}, budget {}) evaluated {} of the space's {} candidates\n",
            s.strategy, s.budget, summary.total, s.space
        )
    });
    let mut text = searched;
    text += &format!(
        "{} candidates: {} done, {} rejected by constraints, {} failed; {} survivors ({:.1} s)\n\
         results in {}\n",
        summary.total,
        summary.done,
        summary.rejected,
        summary.failed,
        summary.survivors,
        summary.elapsed.as_secs_f64(),
        summary.db,
    );
    text += &checks_line(&summary.checks);
    for (command, what) in next {
        text.push_str(&format!("  {command:width$} {what}\n"));
    }
    text
}

/// The spot checks in one line, or nothing when none was chosen.
fn checks_line(c: &seeker_store::CheckSummary) -> String {
    if c.chosen == 0 {
        return String::new();
    }
    if c.unchecked == c.chosen {
        return format!(
            "spot checks: none made ({} chosen): no worker but one took part, and a worker does not check itself\n",
            c.chosen
        );
    }
    let mut line = format!(
        "spot checks: {} of {} agreed bit for bit",
        c.agreed, c.chosen
    );
    if c.convicted > 0 {
        line += &format!(
            ", {} convicted a worker whose results were evaluated again (seeker status says which)",
            c.convicted
        );
    }
    if c.unresolved > 0 {
        line += &format!(", {} unresolved", c.unresolved);
    }
    if c.open > 0 {
        line += &format!(", {} open", c.open);
    }
    if c.unchecked > 0 {
        line += &format!(", {} unchecked: no other worker was present", c.unchecked);
    }
    line + "\n"
}

/// How the user runs this binary: `seeker`, or through cargo when cargo
/// started it (cargo sets `CARGO` in the environment of what it runs), with
/// the profile this build is.
fn seeker_command(under_cargo: bool) -> &'static str {
    match (under_cargo, cfg!(debug_assertions)) {
        (false, _) => "seeker",
        (true, false) => "cargo run --release -p seeker --",
        (true, true) => "cargo run -p seeker --",
    }
}

/// What a command ended as: done, or with an exit status of its own
/// (`start` stopped early, `health` not serving or unreachable).
enum Ended {
    Done,
    Status(u8),
}

/// The exit status of a `start` that was stopped before the run finished.
const EXIT_STOPPED: u8 = 3;
/// The exit status of a `health` answered with anything but SERVING.
const EXIT_NOT_SERVING: u8 = 4;
/// The exit status of a `health` that got no answer.
const EXIT_UNREACHABLE: u8 = 5;
/// The exit status of a `start` whose run was cancelled by a Cancel call.
const EXIT_CANCELLED: u8 = 6;

fn run(cli: Cli) -> anyhow::Result<Ended> {
    // At a terminal the progress line tells the story and only warnings
    // belong beside it; a log collector wants the events.
    let level = match cli.log_format {
        LogFormat::Text => "warn",
        LogFormat::Json => "info",
    };
    seeker_client::logging::init(cli.log_format, level);
    match cli.command {
        Command::Start(a) => {
            let tls = match (&a.tls_cert, &a.tls_key) {
                (Some(cert), Some(key)) => Some(ServerTls::from_files(
                    cert,
                    key,
                    a.tls_client_ca.as_deref(),
                )?),
                _ => None,
            };
            let local_workers = match a.local_workers {
                Some(n) => n,
                None if tls.is_some() => 0,
                None => std::thread::available_parallelism().map_or(1, |n| n.get()),
            };
            let lease_ttl = std::time::Duration::from_secs_f64(a.lease_ttl);
            let owner_lease = std::time::Duration::from_secs_f64(a.owner_lease);
            let progress = match (a.quiet, cli.log_format) {
                (true, _) => Progress::Off,
                (false, LogFormat::Text) if std::io::stderr().is_terminal() => Progress::Line,
                (false, LogFormat::Text) => Progress::Lines,
                (false, LogFormat::Json) => Progress::Log,
            };
            let cfg = StartConfig {
                space: a.space,
                db: a.db,
                listen: a.listen,
                http: Some(a.http),
                local_workers,
                token_file: a.token_file,
                tls,
                insecure_no_token: a.insecure_no_token,
                metrics_without_token: a.metrics_without_token,
                bench_eval: a.evaluator == EvaluatorArg::Bench,
                progress,
                lease_ttl,
                standby: a.standby,
                owner_lease,
                max_candidates: a.max_candidates,
                spot_checks: seeker_coordinator::CheckPolicy {
                    share: a.spot_checks,
                    front: a.check_front,
                },
            };
            let rt = runtime()?;
            let summary = rt.block_on(async {
                let stop = seeker_client::shutdown::stop_signal();
                seeker::run::start(&cfg, stop).await
            })?;
            if summary.cancelled {
                seeker::say!(
                    "seeker: the run was cancelled with {} of {} jobs settled, all kept in {}; a cancelled run stays cancelled",
                    summary.done + summary.rejected + summary.failed,
                    summary.total,
                    summary.db
                );
                return Ok(Ended::Status(EXIT_CANCELLED));
            }
            if !summary.finished {
                seeker::say!(
                    "seeker: stopped with {} of {} jobs settled, all kept in {}; the same command resumes the run",
                    summary.done + summary.rejected + summary.failed,
                    summary.total,
                    summary.db
                );
                return Ok(Ended::Status(EXIT_STOPPED));
            }
            out(&start_summary(&summary, &cfg.space, cfg.db.as_deref()))?;
        }
        Command::Status(a) => {
            if (a.space.is_some() || a.db.is_some()) && a.tls.tls_ca.is_some() {
                anyhow::bail!("--tls-ca is for a seeker: give it with --seeker https://...");
            }
            if a.seeker.len() > 1 {
                return owner_status(&a.seeker, a.token_file.as_deref(), &a.tls, a.json);
            }
            let source = match (a.space, a.db, a.seeker.into_iter().next()) {
                (Some(p), _, _) => RunSource::Space(p),
                (None, Some(url), _) => RunSource::Db(url),
                (None, None, seeker) => RunSource::Seeker {
                    // A certificate names a host rather than an address
                    // more often than not.
                    url: seeker.unwrap_or_else(|| match a.tls.tls_ca {
                        Some(_) => "https://localhost:50051".into(),
                        None => "http://127.0.0.1:50051".into(),
                    }),
                    token: load_token(a.token_file.as_deref())?,
                    tls: a.tls.load()?,
                },
            };
            let (status, live) = runtime()?.block_on(seeker::results::status(&source))?;
            if a.json {
                out(&format!(
                    "{}\n",
                    seeker_client::control::status_json(&status)
                ))?;
            } else {
                out(&seeker_client::control::render_status(
                    &status,
                    seeker_coordinator::now_ms(),
                    live,
                ))?;
            }
        }
        Command::Survivors(a) => {
            let source = a.source.into_source(a.token_file.as_deref(), &a.tls)?;
            let rt = runtime()?;
            let columns = match (a.format, a.all_columns) {
                (Format::Table, false) => rt.block_on(seeker::results::criteria(&source))?,
                _ => vec![],
            };
            print_rows(
                &rt,
                &source,
                seeker::export::Which::Survivors,
                a.format,
                &columns,
            )?;
        }
        Command::Export(a) => {
            let source = a.source.into_source(a.token_file.as_deref(), &a.tls)?;
            let rt = runtime()?;
            let which = if a.all {
                seeker::export::Which::All
            } else {
                seeker::export::Which::Survivors
            };
            print_rows(&rt, &source, which, a.format, &[])?;
        }
        Command::View(a) => {
            let token = load_token(a.token_file.as_deref())?;
            let source = a.source.into_source(a.token_file.as_deref(), &a.tls)?;
            runtime()?.block_on(async {
                let stop = seeker_client::shutdown::stop_signal();
                // The port first: a taken one is said before anything is read.
                let listener = tokio::net::TcpListener::bind(a.listen).await.map_err(|e| {
                    anyhow::anyhow!(seeker::run::listen_text("--http", a.listen, &e))
                })?;
                let (view, what) = seeker::results::open_view(&source).await?;
                seeker::say!(
                    "seeker: viewer of {what} at http://{}/",
                    listener.local_addr()?
                );
                seeker_viewer::serve(listener, view, token, stop).await?;
                anyhow::Ok(())
            })?;
        }
        Command::RetryFailed(a) => {
            let (url, again) = match (a.space, a.db) {
                (Some(space), None) => (
                    seeker_model::spec::default_db(&space),
                    format!("seeker start --space {}", space.display()),
                ),
                (None, Some(url)) => (url.clone(), format!("seeker start --db {url} --space ...")),
                _ => anyhow::bail!("give one of --space or --db"),
            };
            let n = runtime()?.block_on(seeker::retry::retry_failed(&url))?;
            if n == 0 {
                out(&format!("no failed jobs in {url}\n"))?;
            } else {
                let jobs = if n == 1 { "job" } else { "jobs" };
                out(&format!(
                    "re-queued {n} failed {jobs} in {url}: a running seeker leases them again; \
                     after a finished run, `{again}` evaluates them\n"
                ))?;
            }
        }
        Command::Health(a) => {
            let tls = a.tls.load()?;
            let timeout = std::time::Duration::from_secs_f64(a.timeout);
            let url = seeker_client::health::health_url(&a.addr, &tls);
            match runtime()?.block_on(seeker_client::health::check(&a.addr, &tls, timeout)) {
                Ok(Health::Serving) => out("serving\n")?,
                Ok(Health::NotServing(status)) => {
                    seeker::say!(
                        "seeker: the seeker at {url} answered {}, not SERVING",
                        status.as_str_name()
                    );
                    return Ok(Ended::Status(EXIT_NOT_SERVING));
                }
                Err(e @ HealthError::BadUrl { .. }) => return Err(e.into()),
                Err(e) => {
                    seeker::say!("error: {e}");
                    return Ok(Ended::Status(EXIT_UNREACHABLE));
                }
            }
        }
        Command::Simulate(args) => {
            let cfg = args.into_config()?;
            let report = simulate(&cfg)?;
            if cfg.json {
                out(&format!("{}\n", report.json()))?;
            } else {
                out(&report.table())?;
            }
        }
        Command::Terrain(args) => {
            let config = args.into_config()?;
            let report = terrain_cmd::run(&config);
            if config.json {
                out(&format!("{}\n", serde_json::to_string_pretty(&report)?))?;
            } else {
                out(&format!("{}\n", report.to_text()))?;
            }
        }
        Command::Filter(args) => {
            let config = args.into_config()?;
            let summary = filter_cmd::run(&config)?;
            filter_cmd::report(&config, &summary);
        }
        Command::Cycle(args) => {
            let config = args.into_config()?;
            let report = cycle_cmd::run(&config)?;
            if config.json {
                out(&format!("{}\n", serde_json::to_string_pretty(&report)?))?;
            } else {
                out(&format!("{}\n", report.to_text()))?;
            }
        }
    }
    Ok(Ended::Done)
}

/// `seeker status` with several seekers: asks the run's owner among them
/// (`seeker::owner_status`) and names it, in text or in the JSON object's
/// `asked` and `passed_over`.
fn owner_status(
    urls: &[String],
    token_file: Option<&std::path::Path>,
    tls: &ClientTlsArgs,
    json: bool,
) -> anyhow::Result<Ended> {
    let token = load_token(token_file)?;
    let tls = tls.load()?;
    let found = runtime()?.block_on(seeker::owner_status::status(urls, token.as_deref(), &tls))?;
    if json {
        let mut value: serde_json::Value =
            serde_json::from_str(&seeker_client::control::status_json(&found.status))?;
        value["asked"] = serde_json::Value::from(found.asked.clone());
        value["passed_over"] = found
            .passed_over
            .iter()
            .map(|(url, why)| serde_json::json!({ "seeker": url, "why": why }))
            .collect();
        out(&format!("{value}\n"))?;
    } else {
        out(&seeker::owner_status::asked_line(&found))?;
        out(&seeker_client::control::render_status(
            &found.status,
            seeker_coordinator::now_ms(),
            true,
        ))?;
    }
    Ok(Ended::Done)
}

/// Whether `e` is a write to a reader that has gone away.
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// A number of seconds in `lo..=hi` (above 0 when `lo` is 0), read by clap,
/// so that a value out of range is a usage error (status 2) naming the flag.
fn seconds_within(text: &str, lo: f64, hi: f64) -> Result<f64, String> {
    let x: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number of seconds"))?;
    let low_ok = if lo == 0.0 { x > 0.0 } else { x >= lo };
    if x.is_finite() && low_ok && x <= hi {
        Ok(x)
    } else if lo == 0.0 {
        Err(format!(
            "must be more than 0 and at most {hi} seconds, not {x}"
        ))
    } else {
        Err(format!("must be between {lo} and {hi} seconds, not {x}"))
    }
}

fn lease_ttl_s(text: &str) -> Result<f64, String> {
    seconds_within(text, 1.0, 3600.0)
}

fn check_share(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if (0.0..=1.0).contains(&x) => Ok(x),
        Ok(x) => Err(format!("{x} is not a share: give a number from 0 to 1")),
        Err(_) => Err(format!(
            "`{text}` is not a number: give a share from 0 to 1"
        )),
    }
}

fn on_off(text: &str) -> Result<bool, String> {
    match text.trim() {
        "on" => Ok(true),
        "off" => Ok(false),
        other => Err(format!("`{other}` is neither `on` nor `off`")),
    }
}

fn owner_lease_s(text: &str) -> Result<f64, String> {
    seconds_within(text, 1.0, 600.0)
}

fn timeout_s(text: &str) -> Result<f64, String> {
    seconds_within(text, 0.0, 3600.0)
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(Ended::Done) => ExitCode::SUCCESS,
        Ok(Ended::Status(code)) => ExitCode::from(code),
        // `seeker survivors | head`: the reader has all it wanted.
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            // One line, each cause once; the worker ends the same way.
            seeker::say!("{}", seeker_client::logging::error_text(e.chain()));
            ExitCode::FAILURE
        }
    }
}
