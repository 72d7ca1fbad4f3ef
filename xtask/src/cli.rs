//! The command line of `cargo xtask`: its subcommands and their arguments.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::presets::Suite;
use crate::{bench, mujoco_setup, pack, slurm, slurm_local};
use sa_report::reference;

#[derive(Parser)]
#[command(
    name = "xtask",
    about = "Developer tasks for the skill-action workspace"
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Cmd,
}

#[derive(Subcommand)]
pub(crate) enum Cmd {
    /// Build `sa`, train the grid of runs of a preset, and write the report.
    ReproducePaper(ReproduceArgs),
    /// Write the report (report.md, summary.json, figures) from existing runs.
    Plot(PlotArgs),
    /// Rewrite a grid's report from its run directories (`plot --runs DIR/runs --out DIR`),
    /// wherever they were trained (a cluster's shared file system, a copy).
    Report(ReportArgs),
    /// A grid's finished runs as one small .tar.gz (config, status, the metrics kept), which
    /// unpacks into run directories a grid re-run counts finished and the report reads.
    PackRuns(pack::PackArgs),
    /// A single-node Slurm on this machine (for the Slurm executor's tests and trials).
    SlurmLocal(slurm_local::SlurmLocalArgs),
    /// Build `sa` and measure env-steps/s of whole training runs per algorithm and backend.
    Bench(bench::BenchArgs),
    /// Install the pinned mujoco and gymnasium wheels into `.mujoco/` and prepare linking.
    SetupMujoco(mujoco_setup::SetupMujocoArgs),
    /// The skill analysis of an SA checkpoint: skill timelines, W_S heatmap, perturbation
    /// analysis (and durations over training when the run's metrics.csv is beside it).
    Analyze(AnalyzeArgs),
    /// Regenerate crates/report/data/paper_1m.csv (the paper's numbers at 1M steps) from a reference CSV.
    PaperTable(PaperTableArgs),
}

#[derive(Args)]
pub(crate) struct AnalyzeArgs {
    /// An SA checkpoint, e.g. RUN/checkpoints/latest.ckpt.
    #[arg(long, value_name = "PATH")]
    pub(crate) checkpoint: PathBuf,
    /// Where to write skills.json, the figures and analysis.md.
    #[arg(long, value_name = "DIR")]
    pub(crate) out: PathBuf,
    /// Independent episodes for the skill timelines.
    #[arg(long, default_value_t = 4)]
    pub(crate) episodes: usize,
    /// Use this training binary instead of building `sa` with cargo.
    #[arg(long, value_name = "PATH")]
    pub(crate) sa_bin: Option<PathBuf>,
}

#[derive(Args)]
pub(crate) struct PaperTableArgs {
    /// The SA authors' curves (columns env, algorithm, variant, run, step, return_last20_mean,
    /// episodes; plain or gzip-compressed), or `paper` for the shipped
    /// crates/report/data/reference/sa_paper_mujoco_curves.csv.gz (with `--transfer`:
    /// sa_paper_transfer_curves.csv.gz).
    #[arg(long, value_name = "FILE.csv[.gz]|paper", default_value = reference::SHIPPED_WORD)]
    pub(crate) reference: PathBuf,
    /// The step of the table.
    #[arg(long, default_value = "1e6", value_parser = sa_run::parse_steps, conflicts_with = "transfer")]
    pub(crate) step: u64,
    /// The transfer table instead: every pair at the end of task 1 (1M) and of task 2 (2M),
    /// into crates/report/data/paper_transfer.csv.
    #[arg(long)]
    pub(crate) transfer: bool,
    /// Output [default: crates/report/data/paper_1m.csv, or paper_transfer.csv].
    #[arg(long, value_name = "FILE.csv")]
    pub(crate) out: Option<PathBuf>,
}

#[derive(Args)]
pub(crate) struct ReproduceArgs {
    /// Preset from xtask/presets.toml (smoke, quick, paper, ablation, ...; an unknown name
    /// lists them all).
    #[arg(long, default_value = "smoke")]
    pub(crate) scale: String,
    /// Environment suite: rapier (embedded, no system libraries) or mujoco (Gymnasium v5;
    /// `cargo xtask setup-mujoco` first).
    #[arg(long, value_enum, default_value = "rapier")]
    pub(crate) suite: Suite,
    /// Algorithms, comma-separated (overrides the preset).
    #[arg(long, value_name = "A,B")]
    pub(crate) algos: Option<String>,
    /// Environment ids, comma-separated (overrides the preset).
    #[arg(long, value_name = "E1,E2")]
    pub(crate) envs: Option<String>,
    /// Number of seeds; runs use seeds 1..=N (overrides the preset).
    #[arg(long, value_name = "N")]
    pub(crate) seeds: Option<u64>,
    /// Environment steps per run, e.g. 20480 or 2e6 (overrides the preset).
    #[arg(long, value_name = "N", value_parser = sa_run::parse_steps)]
    pub(crate) steps: Option<u64>,
    /// Runs in parallel [default: number of cores].
    #[arg(long, value_name = "N")]
    pub(crate) jobs: Option<usize>,
    /// Output directory [default: <workspace>/results/<scale>-<suite>].
    #[arg(long, value_name = "DIR")]
    pub(crate) out: Option<PathBuf>,
    /// Use this training binary instead of building `sa` with cargo.
    #[arg(long, value_name = "PATH")]
    pub(crate) sa_bin: Option<PathBuf>,
    /// Published curves to draw dashed beside ours, from a CSV (plain or gzip-compressed) with
    /// the columns env, algorithm, variant, run, step, return_last20_mean, episodes; `paper`: the
    /// SA authors' curves shipped in crates/report/data/reference/.
    #[arg(long, value_name = "FILE.csv[.gz]|paper")]
    pub(crate) reference: Option<PathBuf>,
    /// Skip the skill analysis of one SA run per env.
    #[arg(long)]
    pub(crate) no_skill_analysis: bool,
    /// Where the runs train: local processes, or one Slurm job array.
    #[arg(long, value_enum, default_value = "local")]
    pub(crate) executor: Executor,
    #[command(flatten)]
    pub(crate) slurm: slurm::SlurmArgs,
    /// Print the runs still to do, in the order they would run, and how long they would take
    /// here (and, with --executor slurm, the array script), then stop.
    #[arg(long)]
    pub(crate) dry_run: bool,
    /// Train this grid into an --out that holds another grid (another --scale, or fewer
    /// runs): its runs go beside the others in runs/, and the report, summary and manifest then
    /// describe this grid alone. Without it that is refused.
    #[arg(long)]
    pub(crate) add_to_grid: bool,
    /// First measure each algorithm (or variant) on each env that has no rate measured here
    /// yet: one short run (10,240 steps), `--jobs` at a time, into calibration-<suite>/ beside
    /// the output directory. Its rates order the grid and give --dry-run's estimate.
    #[arg(long)]
    pub(crate) calibrate: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Executor {
    Local,
    Slurm,
}

#[derive(Args)]
pub(crate) struct ReportArgs {
    /// The grid's output directory (holding runs/).
    #[arg(long, value_name = "DIR")]
    pub(crate) out: PathBuf,
    /// Published curves to draw dashed beside ours (see reproduce-paper --reference).
    #[arg(long, value_name = "FILE.csv[.gz]|paper")]
    pub(crate) reference: Option<PathBuf>,
}

#[derive(Args)]
pub(crate) struct PlotArgs {
    /// Directory holding run directories named ALGO__ENV__sSEED.
    #[arg(long, value_name = "DIR")]
    pub(crate) runs: PathBuf,
    /// Where to write report.md, summary.json and figures/.
    #[arg(long, value_name = "DIR")]
    pub(crate) out: PathBuf,
    /// Steps per run, for the grid spacing [default: the last logged step].
    #[arg(long, value_name = "N", value_parser = sa_run::parse_steps)]
    pub(crate) steps: Option<u64>,
    /// Published curves to draw dashed beside ours (see reproduce-paper --reference; `paper`:
    /// the shipped ones).
    #[arg(long, value_name = "FILE.csv[.gz]|paper")]
    pub(crate) reference: Option<PathBuf>,
}
