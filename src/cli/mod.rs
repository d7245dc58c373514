//! The command-line adapter: argument parsing, files, progress bars and output formats around
//! the library. Errors carry context for every file operation; [`Failure`] maps them to exit
//! codes (1: a check failed, 2: bad input or usage).

/// `println!` that returns the write's error instead of panicking: a reader that has gone (a
/// broken pipe, `uwhunt diff a b | head -1`) ends the program quietly (see [`is_broken_pipe`]).
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($t)*).map_err(anyhow::Error::from)
    }};
}

/// `print!` as [`outln!`].
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout().lock(), $($t)*).map_err(anyhow::Error::from)
    }};
}

mod bench;
pub mod eval;
mod matchups;
mod paper;
mod train;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use crate::config::{Config, DEFAULT_TOML};
use crate::msg::RunEnd;
use crate::record;

mod commands;
mod diff;
mod signals;
mod whatif;

use commands::*;
use diff::cmd_diff;
use whatif::cmd_keep_going;

/// The default recording path of `uwhunt record` when no `-o` is given.
pub const DEFAULT_RECORDING: &str = "out/run.mcap";

#[derive(Debug, Parser)]
#[command(
    name = "uwhunt",
    version,
    about = "Deterministic log-and-replay platform for underwater multi-UUV target hunting",
    after_help = "Examples:\n  uwhunt record --episodes 5 -o run.mcap\n  uwhunt info run.mcap --json\n  uwhunt replay run.mcap\n  uwhunt diff a.mcap b.mcap\n  uwhunt config --print-default > scenario.toml\n  uwhunt bench\n\nEnvironment:\n  UWHUNT_ISA=auto|scalar|sse2|avx2|avx512   the network kernels' instruction set (default: the\n                                           best this CPU has; every one computes the same bits)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

// Parsed once per process, so the size of its largest variant (`paper`) costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate a run and record every decision slot to an MCAP file.
    #[command(
        after_help = "Examples:\n  uwhunt record                      # the built-in paper scenario, to out/run.mcap\n  uwhunt record --config s.toml --seed 7 --episodes 100 -o run.mcap\n  uwhunt record --set delay.model=none --set disturbance.tau_max_n=10 --json\n  uwhunt record --substeps -o fine.mcap   # also every physics sub-step"
    )]
    Record(RecordArgs),
    /// Describe an MCAP file: run, episodes, outcomes, channels and counts.
    #[command(after_help = "Examples:\n  uwhunt info run.mcap\n  uwhunt info run.mcap --json")]
    Info {
        file: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Re-simulate a recording from what it holds and prove it bit-identical.
    #[command(
        after_help = "A training recording (uwhunt train's .train.mcap) is replayed by training again from its config and seed: every /train/episode and every recorded slot is compared.\n\nExit codes: 0 identical, 1 a message differs, 2 not replayable.\n\nExamples:\n  uwhunt replay run.mcap\n  uwhunt replay run.mcap --episodes 3..5    # episodes 3 and 4 only\n  uwhunt replay run.mcap --json\n  uwhunt replay m.train.mcap                # trains again, compares everything\n  uwhunt replay m.train.mcap --episodes 300..400 --checkpoints m.ckpt\n  uwhunt replay run.mcap --keep-going --set disturbance.tau_max_n=20 --rrd whatif.rrd   # a what-if, past every mismatch"
    )]
    Replay {
        file: PathBuf,
        /// Replay only these episodes: `A..B` (B excluded), `A..=B` or `A`.
        #[arg(long, value_name = "RANGE")]
        episodes: Option<String>,
        /// A training's checkpoint directory (`uwhunt train`'s `<stem>.ckpt/`): a range replay
        /// of its training recording goes on from the latest checkpoint at or before the
        /// range's start instead of training from episode 0.
        #[arg(long, value_name = "DIR")]
        checkpoints: Option<PathBuf>,
        /// Re-simulate the whole run and keep going past the first mismatch: per episode the
        /// first divergent slot and field, the largest position gap, whether the outcome
        /// changed (exit 1 when anything differs). It compares the /sim/step of every slot
        /// (by value) and the outcomes, not every message: plain replay checks every byte.
        #[arg(long)]
        keep_going: bool,
        /// With --keep-going: override a key of the recorded config for a what-if, e.g.
        /// --set disturbance.tau_max_n=20 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE", requires = "keep_going")]
        set: Vec<String>,
        /// With --keep-going: write the recorded and the re-simulated run and their gaps to
        /// this Rerun .rrd, as `diff --rrd` does.
        #[arg(long, value_name = "OUT.rrd", requires = "keep_going")]
        rrd: Option<PathBuf>,
        /// Write the .rrd without its footer (the index of every chunk that `rerun rrd verify`
        /// wants and the Rerun SDK holds in memory until the file closes): the export's memory
        /// then stays flat in the run length; `rerun rrd verify` refuses such a file.
        #[arg(long, requires = "rrd")]
        no_footer: bool,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Compare two recordings: config keys first, then every channel message by message.
    #[command(
        after_help = "Exit codes: 0 same, 1 different, 2 bad input.\n\nExamples:\n  uwhunt diff a.mcap b.mcap\n  uwhunt diff a.mcap b.mcap --tolerance 1e-9 --channel /sim/step\n  uwhunt diff a.mcap b.mcap --json"
    )]
    Diff {
        a: PathBuf,
        b: PathBuf,
        /// Numbers closer than this count as equal.
        #[arg(long, default_value_t = 0.0)]
        tolerance: f64,
        /// Compare only this channel (repeatable), e.g. --channel /sim/step.
        #[arg(long = "channel", value_name = "TOPIC")]
        channels: Vec<String>,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
        /// Also write both runs, aligned by episode and slot, and their gaps (position,
        /// heading, belief ages, packet delays, payoff, reward) to this Rerun .rrd (feature
        /// `rerun`).
        #[arg(long, value_name = "OUT.rrd")]
        rrd: Option<PathBuf>,
        /// Write the .rrd without its footer (the index of every chunk that `rerun rrd verify`
        /// wants and the Rerun SDK holds in memory until the file closes): the export's memory
        /// then stays flat in the run length; `rerun rrd verify` refuses such a file.
        #[arg(long, requires = "rrd")]
        no_footer: bool,
    },
    /// Export a recording (or a `uwhunt paper` directory) to a Rerun .rrd file, or a recording
    /// to a Foxglove MCAP file (json messages, Foxglove's schemas).
    #[command(
        after_help = "Examples:\n  uwhunt export run.mcap              # writes run.rrd\n  uwhunt export run.mcap -o ep3.rrd --episodes 3\n  uwhunt export m.train.mcap          # a training's curves beside its recorded episodes\n  rerun run.rrd\n  uwhunt export --format foxglove run.mcap -o run.foxglove.mcap   # open in Foxglove with tools/foxglove-layout.json"
    )]
    Export {
        file: PathBuf,
        /// Output file (default: the input with .rrd, or .foxglove.mcap).
        #[arg(short = 'o', long = "output", value_name = "FILE")]
        output: Option<PathBuf>,
        /// Export only these episodes: `A..B` (B excluded), `A..=B` or `A`.
        #[arg(long, value_name = "RANGE")]
        episodes: Option<String>,
        /// The viewer: `rrd` (Rerun) or `foxglove`.
        #[arg(long, value_enum, default_value_t = ExportFormat::Rrd)]
        format: ExportFormat,
        /// Write the .rrd without its footer (the index of every chunk that `rerun rrd verify`
        /// wants and the Rerun SDK holds in memory until the file closes): the export's memory
        /// then stays flat in the run length; `rerun rrd verify` refuses such a file.
        #[arg(long)]
        no_footer: bool,
    },
    /// Evaluate a hunters-vs-target matchup over N seeded episodes (in parallel).
    #[command(
        after_help = "Examples:\n  uwhunt eval --hunters game --target flee --episodes 200\n  uwhunt eval --hunters pursuit --target game --set delay.model=none --json\n  uwhunt eval --hunters game --target game --threads 1 -o eval.mcap\n  uwhunt eval --model out/dqn.uwm --episodes 200 --vs pursuit   # a model beside pursuit, same seeds\n  uwhunt eval --table docs/matchups.md                           # the matchup table of every scenario\n  uwhunt eval --table mine.md --config s.toml --model out/dqn.uwm"
    )]
    Eval(eval::EvalArgs),
    /// Train the hunters with the modified DQN (SPEC 10): a model file, a training recording and
    /// checkpoints.
    #[command(
        after_help = "Examples:\n  uwhunt train -o out/dqn.uwm                       # 5000 episodes on the paper scenario\n  uwhunt train --episodes 200 --set dqn.observation=baseline -o out/base.uwm\n  uwhunt train --episodes 1000 --checkpoint-every 100 -o out/m.uwm\n  uwhunt train --resume out/m.ckpt/ep0000500.ckpt -o out/m.uwm\n  uwhunt eval --model out/dqn.uwm --episodes 200"
    )]
    Train(train::TrainArgs),
    /// The paper's Fig. 3 grid from one command: train every cell (delay x disturbance x DQN
    /// variant) with every seed in parallel, run the reference teams, judge the claims with
    /// tests across seeds, and write report.md, report.json, the figures and paper.rrd.
    #[command(
        after_help = "Examples:\n  uwhunt paper                               # one seed, 5000 episodes per cell, like the paper\n  uwhunt paper --seeds 10                    # seeds 1..=10: enough for the claims' tests to decide\n  uwhunt paper --seeds 1,4,9 --levels 0,20   # a list of seeds, two disturbance levels\n  uwhunt paper --episodes 200 --out out/quick --jobs 2\n  uwhunt paper --seeds 12                    # a 10-seed directory: only seeds 11 and 12 run\n  uwhunt export out/paper                    # paper.rrd again, from the runs' recordings\n\nOn a cluster (tools/slurm/submit.sh does all three):\n  uwhunt paper plan --out grid --seeds 10    # prints the number of units N\n  uwhunt paper run --out grid --index K      # K = 0..N-1, or $SLURM_ARRAY_TASK_ID\n  uwhunt paper report --out grid",
        args_conflicts_with_subcommands = true
    )]
    Paper(paper::PaperArgs),
    /// A factorial experiment from a file: every condition (a combination of the factors'
    /// levels) with every treatment and seed, the manipulation checks of every factor on a
    /// reference team, then the pre-registered hypotheses judged with seeds and intervals.
    #[command(
        after_help = "Examples:\n  uwhunt sweep experiments/delay-dose.toml --out out/delay-dose\n  uwhunt sweep experiments/delay-dose.toml --out out/quick --seeds 3 --episodes 300 --eval-episodes 50\n  uwhunt sweep experiments/fig3.toml --out out/fig3 --jobs 2\n\nOn a cluster (the units of `paper`; tools/slurm/submit.sh DIR runs a planned sweep):\n  uwhunt sweep plan experiments/delay-dose.toml --out dd   # prints the number of units N\n  uwhunt sweep run --out dd --index K                      # K = 0..N-1, or $SLURM_ARRAY_TASK_ID\n  uwhunt sweep report --out dd",
        args_conflicts_with_subcommands = true
    )]
    Sweep(paper::SweepArgs),
    /// Print or check scenario configurations.
    #[command(
        after_help = "Examples:\n  uwhunt config --print-default > scenario.toml\n  uwhunt config --check scenario.toml --set scenario.num_uuvs=4"
    )]
    Config {
        /// Print the complete, commented default configuration.
        #[arg(long)]
        print_default: bool,
        /// Validate a config file (with any --set overrides) and print it in canonical form.
        #[arg(long, value_name = "FILE")]
        check: Option<PathBuf>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Measure decision slots per second (without and with recording, replay, game) and the
    /// network's speed (gradient step on every instruction set, acting, DQN training).
    #[command(
        after_help = "Examples:\n  uwhunt bench\n  uwhunt bench --episodes 50 --json\n  uwhunt bench --nn                  # only the network: gradient step, every path, acting, training\n  uwhunt bench --bare --json         # only the simulator without recording (seconds, for a peer beside it)\n  UWHUNT_ISA=sse2 uwhunt bench --nn  # force one instruction set (same bits, another speed)"
    )]
    Bench(bench::BenchArgs),
}

/// Scenario selection shared by the commands that simulate.
#[derive(Debug, Clone, Args)]
pub struct ScenarioArgs {
    /// A TOML scenario (keys left out keep their defaults; see `uwhunt config --print-default`).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one key, e.g. --set delay.model=none (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Master seed (same as --set run.seed=N).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Number of episodes (same as --set run.episodes=N).
    #[arg(long)]
    pub episodes: Option<u32>,
    /// A trained model (`uwhunt train -o`) for the hunters (implies --set policy.hunters=dqn).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
}

impl ScenarioArgs {
    /// Loads, overrides and validates the config.
    pub fn load(&self) -> Result<Config> {
        let text = match &self.config {
            Some(p) => std::fs::read_to_string(p)
                .with_context(|| format!("cannot read config file {}", p.display()))?,
            None => String::new(),
        };
        let mut sets = Vec::new();
        if self.model.is_some() {
            sets.push("policy.hunters=dqn".to_string());
        }
        sets.extend(self.set.iter().cloned());
        if let Some(s) = self.seed {
            sets.push(format!("run.seed={s}"));
        }
        if let Some(e) = self.episodes {
            sets.push(format!("run.episodes={e}"));
        }
        let cfg =
            Config::from_toml_with_overrides(&text, &sets).map_err(|e| match &self.config {
                Some(p) => anyhow::Error::new(e).context(format!("in config {}", p.display())),
                None => anyhow::Error::new(e),
            })?;
        Ok(cfg)
    }

    /// Loads the config and the model (if any) into a [`Sim`](crate::core::world::Sim).
    pub fn load_sim(&self) -> Result<crate::policies::World> {
        let cfg = self.load()?;
        let model = self.model.as_deref().map(load_model).transpose()?;
        let sim = crate::policies::World::new(&cfg, model.map(std::sync::Arc::new)).with_context(
            || match &self.model {
                Some(p) => format!("model {}", p.display()),
                None => "policy".to_string(),
            },
        )?;
        Ok(sim)
    }
}

/// Reads and checks a model file.
pub fn load_model(path: &Path) -> Result<crate::learn::dqn::Model> {
    let bytes =
        std::fs::read(path).with_context(|| format!("cannot read model {}", path.display()))?;
    crate::learn::dqn::Model::from_bytes(&bytes)
        .with_context(|| format!("cannot load model {}", path.display()))
}

#[derive(Debug, Args)]
pub struct RecordArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Output file (default: out/run.mcap).
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// Also export the recording to this Rerun .rrd file.
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    /// Also record every physics sub-step on /sim/substep.
    #[arg(long)]
    pub substeps: bool,
    /// Print the run summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// A failed check (exit code 1), as opposed to bad input (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct CheckFailed(pub String);

/// The environment variable that forces the network's kernels onto one instruction set.
pub const ISA_ENV: &str = "UWHUNT_ISA";

/// Sets the network kernels' instruction set from `UWHUNT_ISA` (`auto`, unset or empty: the
/// best the CPU has). Every path computes the same bits, so this changes speed only; a name the
/// CPU cannot run is refused (exit 2).
pub fn select_kernels() -> Result<crate::learn::nn::isa::Isa> {
    use crate::learn::nn::isa;
    let value = match std::env::var(ISA_ENV) {
        Ok(v) => v,
        Err(std::env::VarError::NotPresent) => String::new(),
        Err(std::env::VarError::NotUnicode(v)) => {
            anyhow::bail!("{ISA_ENV}={v:?} is not a name (auto, scalar, sse2, avx2, avx512)")
        }
    };
    let choice = isa::Isa::parse(&value).with_context(|| format!("{ISA_ENV}={value:?}"))?;
    isa::set_default(choice).with_context(|| format!("{ISA_ENV}={value:?}"))
}

/// The viewer an export is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// A Rerun `.rrd` (feature `rerun`).
    Rrd,
    /// A Foxglove MCAP file: json messages with Foxglove's published schemas.
    Foxglove,
}

/// Runs a parsed command line. The returned error's exit code is [`exit_code`].
pub fn run(cli: Cli) -> Result<()> {
    select_kernels()?;
    signals::install_faults()?;
    if cli.command.polls_stop() {
        signals::install_stop_handlers()?;
    }
    match cli.command {
        Command::Record(args) => cmd_record(args),
        Command::Info { file, json } => cmd_info(&file, json),
        Command::Export {
            file,
            output,
            episodes,
            format,
            no_footer,
        } => cmd_export(&file, output, episodes.as_deref(), format, !no_footer),
        Command::Replay {
            file,
            episodes,
            checkpoints,
            keep_going,
            set,
            rrd,
            no_footer,
            json,
        } => {
            if keep_going {
                if episodes.is_some() || checkpoints.is_some() {
                    anyhow::bail!(
                        "--keep-going re-simulates the whole run: no --episodes or --checkpoints"
                    );
                }
                cmd_keep_going(&file, &set, rrd.as_deref(), !no_footer, json)
            } else {
                cmd_replay(&file, episodes.as_deref(), checkpoints.as_deref(), json)
            }
        }
        Command::Diff {
            a,
            b,
            tolerance,
            channels,
            json,
            rrd,
            no_footer,
        } => cmd_diff(
            &a,
            &b,
            tolerance,
            &channels,
            json,
            rrd.as_deref(),
            !no_footer,
        ),
        Command::Config {
            print_default,
            check,
            set,
        } => cmd_config(print_default, check, set),
        Command::Bench(args) => bench::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Train(args) => train::run(args),
        Command::Paper(args) => paper::run(args),
        Command::Sweep(args) => paper::run_sweep(args),
    }
}

pub use signals::fault_report;

/// Whether `e` is stdout's reader having gone away (EPIPE): the program then ends quietly with
/// exit 0, as ripgrep does.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// The exit code for an error: 1 for a failed check, 75 for a training stopped by a signal at a
/// checkpoint, 128 + the signal for other work a signal ended, 2 for anything else (bad input,
/// a file that cannot be written).
pub fn exit_code(e: &anyhow::Error) -> u8 {
    if let Some(code) = signals::exit_code(e) {
        code
    } else if e.downcast_ref::<CheckFailed>().is_some() {
        1
    } else {
        2
    }
}

/// A progress bar over `len` episodes on stderr; hidden when stderr is not a terminal.
pub fn episode_bar(len: u64) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} episodes {msg} [{elapsed}<{eta}]")
            .expect("the template is valid"),
    );
    bar
}
