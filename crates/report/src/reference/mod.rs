//! Published learning curves (`--reference FILE.csv[.gz]` or `--reference paper`) and the
//! paper's own numbers at 1M steps.
//!
//! The CSV has the columns `env, algorithm, variant, run, step, return_last20_mean, episodes`:
//! per published run, the mean of its last 20 training episodes at each logged step (the form
//! of the SA authors' runs, shipped gzip-compressed in `crates/report/data/reference/`, see its
//! README.md; a gzip file is read as such whatever its name). Our environments
//! and algorithms are matched to its cells by task name (`rapier/HalfCheetah-v0`,
//! `HalfCheetah-v5` and `HalfCheetah-v2` are all `HalfCheetah`) and by [`paper_label`].
//! Every variant of a cell is pooled (for example the SA authors' 1- and 4-worker Hopper runs).
//!
//! `crates/report/data/paper_1m.csv` is this module's [`at_step`] over the SA authors' file at 1M steps,
//! written by `cargo xtask paper-table` (docs/decisions.md §5.1 lists the same numbers);
//! reports use it when no `--reference` is given.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use sa_run::Algo;

use crate::stats::{self, Band, Curve};

pub mod transfer;

/// Where the shipped curves are, relative to the workspace root.
pub const SHIPPED_DIR: &str = "crates/report/data/reference";

/// The embedded table of the paper's numbers at 1M steps, relative to the workspace root.
pub const PAPER_TABLE: &str = "crates/report/data/paper_1m.csv";

/// The word that `--reference` takes for the shipped curves.
pub const SHIPPED_WORD: &str = "paper";

/// The published curves shipped in [`SHIPPED_DIR`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shipped {
    /// The MuJoCo figures' runs (column `env`).
    Mujoco,
    /// The transfer figure's runs (column `pair`, e.g. `walker-walk->backward`).
    Transfer,
}

impl Shipped {
    pub fn file_name(self) -> &'static str {
        match self {
            Shipped::Mujoco => "sa_paper_mujoco_curves.csv.gz",
            Shipped::Transfer => "sa_paper_transfer_curves.csv.gz",
        }
    }

    /// The shipped file under the workspace root `root`.
    pub fn path_in(self, root: &Path) -> PathBuf {
        root.join(SHIPPED_DIR).join(self.file_name())
    }

    /// The shipped file in this crate's directory.
    pub fn path(self) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("data/reference")
            .join(self.file_name())
    }
}

/// A `--reference` argument as a path: the word [`SHIPPED_WORD`] is the shipped file of `kind`
/// in the workspace `root` ([`Shipped::path_in`]); anything else is a path, relative ones to the
/// current directory.
pub fn resolve(arg: &Path, kind: Shipped, root: &Path) -> Result<PathBuf> {
    if arg == Path::new(SHIPPED_WORD) {
        return Ok(kind.path_in(root));
    }
    std::path::absolute(arg).with_context(|| format!("invalid path {}", arg.display()))
}

/// Opens `path`, decompressing it when it starts with the gzip magic bytes.
fn open_maybe_gz(path: &Path) -> Result<Box<dyn Read>> {
    let file = File::open(path).with_context(|| {
        let mut msg = format!("cannot open the reference curves {}", path.display());
        if path.ends_with(Path::new(SHIPPED_DIR).join(Shipped::Mujoco.file_name()))
            || path.ends_with(Path::new(SHIPPED_DIR).join(Shipped::Transfer.file_name()))
        {
            msg.push_str(" (the curves shipped with the repository; is the checkout complete?)");
        }
        msg
    })?;
    let mut reader = BufReader::new(file);
    let head = std::io::BufRead::fill_buf(&mut reader)
        .with_context(|| format!("cannot read {}", path.display()))?;
    Ok(if head.starts_with(&[0x1f, 0x8b]) {
        Box::new(BufReader::new(flate2::bufread::MultiGzDecoder::new(reader)))
    } else {
        Box::new(reader)
    })
}

/// `path` as the report names it: relative to `root` when inside it.
pub fn display_relative(path: &Path, root: &Path) -> String {
    match path.strip_prefix(root) {
        Ok(rel) if !rel.as_os_str().is_empty() => rel.display().to_string(),
        _ => path.display().to_string(),
    }
}

/// The paper's labels for our algorithm names ([`Algo::label`]).
pub fn paper_label(algo: &str) -> Option<&'static str> {
    Algo::from_name(algo).map(Algo::label)
}

/// The task of an environment id: `rapier/HalfCheetah-v0` -> `HalfCheetah`.
pub fn task(env: &str) -> &str {
    let base = env.rsplit('/').next().unwrap_or(env);
    match base.rfind("-v") {
        Some(i) if base[i + 2..].chars().all(|c| c.is_ascii_digit()) && i + 2 < base.len() => {
            &base[..i]
        }
        _ => base,
    }
}

#[derive(Debug, Deserialize)]
struct Row {
    /// The env, or in a transfer file the pair (`cheetah-run->backward`).
    #[serde(alias = "pair")]
    env: String,
    algorithm: String,
    #[serde(default)]
    variant: String,
    run: String,
    step: f64,
    return_last20_mean: f64,
}

/// Published runs: `(task, algorithm label) -> curves`, one per (variant, run).
#[derive(Debug, Default)]
pub struct Reference {
    /// Where the curves came from (shown in the report).
    pub source: String,
    /// The published envs' full ids per task (e.g. `HalfCheetah` -> `HalfCheetah-v2`).
    pub env_ids: BTreeMap<String, String>,
    /// Whether the file is keyed by transfer pair (column `pair`) instead of env.
    pub pairs: bool,
    cells: BTreeMap<(String, String), Vec<Curve>>,
}

impl Reference {
    /// Reads a reference CSV, plain or gzip-compressed, with an error naming the file, the row
    /// and the expected columns. Its [`Reference::source`] is `path` as given.
    pub fn load(path: &Path) -> Result<Reference> {
        Reference::load_shown(path, path.display().to_string())
    }

    /// [`Reference::load`], with the file named in the report relative to the workspace `root`.
    pub fn load_in(path: &Path, root: &Path) -> Result<Reference> {
        Reference::load_shown(path, display_relative(path, root))
    }

    fn load_shown(path: &Path, source: String) -> Result<Reference> {
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(open_maybe_gz(path)?);
        let headers = reader
            .headers()
            .with_context(|| format!("cannot read the header of {}", path.display()))?
            .clone();
        let pairs = !headers.iter().any(|h| h == "env") && headers.iter().any(|h| h == "pair");
        let key = if pairs { "pair" } else { "env" };
        for column in [key, "algorithm", "run", "step", "return_last20_mean"] {
            if !headers.iter().any(|h| h == column) {
                bail!(
                    "{} has no {column:?} column; a reference CSV has the columns \
                     env (or pair), algorithm, variant, run, step, return_last20_mean, episodes",
                    path.display()
                );
            }
        }
        let mut runs: BTreeMap<(String, String, String, String), Curve> = BTreeMap::new();
        let mut env_ids = BTreeMap::new();
        for (i, row) in reader.deserialize::<Row>().enumerate() {
            let row = row.with_context(|| {
                format!(
                    "{}: malformed data row {} (line {})",
                    path.display(),
                    i + 1,
                    i + 2
                )
            })?;
            if !row.step.is_finite() || !row.return_last20_mean.is_finite() {
                continue;
            }
            let t = task(&row.env).to_owned();
            env_ids.entry(t.clone()).or_insert_with(|| row.env.clone());
            let algorithm = if pairs {
                transfer::cell_label(&row.algorithm, &row.variant).to_owned()
            } else {
                row.algorithm
            };
            let curve = runs
                .entry((t, algorithm, row.variant, row.run))
                .or_default();
            curve.xs.push(row.step);
            curve.ys.push(row.return_last20_mean);
        }
        if runs.is_empty() {
            bail!("{} holds no reference curves", path.display());
        }
        let mut cells: BTreeMap<(String, String), Vec<Curve>> = BTreeMap::new();
        for ((t, algo, _, _), mut curve) in runs {
            sort_curve(&mut curve);
            cells.entry((t, algo)).or_default().push(curve);
        }
        Ok(Reference {
            source,
            env_ids,
            pairs,
            cells,
        })
    }

    /// The published runs of `algo` (our name) on `env`'s task.
    pub fn runs(&self, env: &str, algo: &str) -> Option<&[Curve]> {
        let label = paper_label(algo)?;
        self.cells
            .get(&(task(env).to_owned(), label.to_owned()))
            .map(Vec::as_slice)
    }

    /// The published mean curve ± standard error of `algo` on `env`'s task, on a grid of
    /// `grid` steps, cut at `max_step` (so it spans the same steps as our runs).
    pub fn band(&self, env: &str, algo: &str, grid: u64, max_step: f64) -> Option<Band> {
        let runs = self.runs(env, algo)?;
        // Runs that stopped short of our last step would cut the whole band short.
        let long: Vec<&Curve> = runs
            .iter()
            .filter(|c| c.xs.last().is_some_and(|&x| x >= 0.99 * max_step))
            .collect();
        let kept: Vec<&Curve> = if long.is_empty() {
            runs.iter().collect()
        } else {
            long
        };
        let cut: Vec<Curve> = kept
            .into_iter()
            .map(|c| {
                let n = c.xs.partition_point(|&x| x <= max_step);
                Curve {
                    xs: c.xs[..n].to_vec(),
                    ys: c.ys[..n].to_vec(),
                }
            })
            .collect();
        let band = stats::aggregate(&cut, grid);
        (!band.xs.is_empty()).then_some(band)
    }

    /// Every cell as `(task, algorithm label)`.
    pub fn cells(&self) -> impl Iterator<Item = (&str, &str, &[Curve])> {
        self.cells
            .iter()
            .map(|((t, a), c)| (t.as_str(), a.as_str(), c.as_slice()))
    }
}

fn sort_curve(curve: &mut Curve) {
    let mut points: Vec<(f64, f64)> = curve
        .xs
        .iter()
        .copied()
        .zip(curve.ys.iter().copied())
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    curve.xs = points.iter().map(|p| p.0).collect();
    curve.ys = points.iter().map(|p| p.1).collect();
}

/// One published number: mean ± standard error over the runs that reached the step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperNumber {
    pub env: String,
    pub algorithm: String,
    pub n: usize,
    pub step: f64,
    pub mean: f64,
    pub stderr: f64,
}

/// The paper's statistic at `step` for a cell: every run that reached `step` is interpolated
/// there (its last-20-episode mean), then mean ± standard error over runs. Runs that stopped
/// more than 1% short of `step` are left out. None when no run reached it.
pub fn at_step(runs: &[Curve], step: f64) -> Option<(usize, f64, f64)> {
    let values: Vec<f64> = runs
        .iter()
        .filter(|c| c.xs.last().is_some_and(|&x| x >= 0.99 * step))
        .filter_map(|c| stats::interpolate(c, step))
        .collect();
    if values.is_empty() {
        return None;
    }
    let (mean, se) = stats::mean_stderr(&values);
    Some((values.len(), mean, se))
}

/// The table of `crates/report/data/paper_1m.csv`: [`at_step`] at 1M for every cell of `reference`.
pub fn paper_table(reference: &Reference, step: f64) -> Vec<PaperNumber> {
    reference
        .cells()
        .filter_map(|(t, algo, runs)| {
            let (n, mean, stderr) = at_step(runs, step)?;
            Some(PaperNumber {
                env: reference
                    .env_ids
                    .get(t)
                    .cloned()
                    .unwrap_or_else(|| t.to_owned()),
                algorithm: algo.to_owned(),
                n,
                step,
                mean,
                stderr,
            })
        })
        .collect()
}

/// The embedded table (`crates/report/data/paper_1m.csv`).
pub fn embedded_paper_table() -> Result<Vec<PaperNumber>> {
    parse_table(
        include_str!("../../data/paper_1m.csv"),
        PAPER_TABLE,
        "cargo xtask paper-table",
    )
}

/// A table of [`PaperNumber`]s from CSV `text` (the file `name`, regenerated by `command`).
fn parse_table(text: &str, name: &str, command: &str) -> Result<Vec<PaperNumber>> {
    csv::Reader::from_reader(text.as_bytes())
        .deserialize()
        .collect::<Result<Vec<PaperNumber>, _>>()
        .with_context(|| format!("{name} is malformed; regenerate it with `{command}`"))
}

/// The paper's numbers at 1M steps and where they came from: from `reference` when given (and
/// not a transfer file), else the embedded table ([`embedded_paper_table`]).
pub fn paper_numbers(reference: Option<&Reference>) -> Result<(Vec<PaperNumber>, String)> {
    Ok(match reference.filter(|r| !r.pairs) {
        Some(r) => (
            paper_table(r, 1e6),
            format!("computed from `{}` at 1M steps", r.source),
        ),
        None => (
            embedded_paper_table()?,
            format!(
                "`{PAPER_TABLE}`, computed from the authors' logs (`{SHIPPED_DIR}/{}`) by \
                 `cargo xtask paper-table`",
                Shipped::Mujoco.file_name()
            ),
        ),
    })
}

/// The published number for `algo` (our name) on `env`'s task, from `table`.
pub fn lookup<'a>(table: &'a [PaperNumber], env: &str, algo: &str) -> Option<&'a PaperNumber> {
    let label = paper_label(algo)?;
    table
        .iter()
        .find(|p| task(&p.env) == task(env) && p.algorithm == label)
}

/// Writes `table` as CSV text.
pub fn table_csv(table: &[PaperNumber]) -> Result<String> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    for row in table {
        writer
            .serialize(row)
            .context("cannot write the paper table")?;
    }
    let bytes = writer
        .into_inner()
        .map_err(|e| anyhow::anyhow!("cannot write the paper table: {e}"))?;
    String::from_utf8(bytes).context("the paper table is not UTF-8")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tasks_and_labels() {
        assert_eq!(task("rapier/HalfCheetah-v0"), "HalfCheetah");
        assert_eq!(task("HalfCheetah-v5"), "HalfCheetah");
        assert_eq!(task("HalfCheetah-v2"), "HalfCheetah");
        assert_eq!(task("InvertedDoublePendulum-v5"), "InvertedDoublePendulum");
        assert_eq!(task("Toy"), "Toy");
        assert_eq!(task("Toy-vx"), "Toy-vx");
        assert_eq!(paper_label("dac"), Some("DAC+PPO"));
        assert_eq!(paper_label("dqn"), None);
    }

    #[test]
    fn reference_csv_is_read_pooled_and_summarised() {
        let dir = std::env::temp_dir().join(format!("sa-report-ref-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("ref.csv");
        // Two SA variants (pooled), one run that stops before 1M (left out at 1M).
        let mut csv = String::from("env,algorithm,variant,run,step,return_last20_mean,episodes\n");
        for (variant, run, slope, last) in [
            ("a", 0, 1.0, 1_000_000),
            ("b", 0, 3.0, 1_000_000),
            ("a", 1, 5.0, 500_000),
        ] {
            for step in (0..=last).step_by(100_000) {
                let y = slope * step as f64 / 1000.0;
                csv.push_str(&format!(
                    "Toy-v2,SA,{variant},{run},{step},{y},{}\n",
                    step / 1000
                ));
            }
        }
        std::fs::write(&path, csv).unwrap();
        let r = Reference::load(&path).unwrap();
        assert_eq!(r.runs("rapier/Toy-v0", "sa").unwrap().len(), 3);
        assert!(r.runs("rapier/Toy-v0", "ppo").is_none());
        // At 1M: runs a/0 (1000) and b/0 (3000): mean 2000, s.e. 1000.
        assert_eq!(
            at_step(r.runs("Toy", "sa").unwrap(), 1e6),
            Some((2, 2000.0, 1000.0))
        );
        let table = paper_table(&r, 1e6);
        assert_eq!(table.len(), 1);
        assert_eq!(table[0].env, "Toy-v2");
        let text = table_csv(&table).unwrap();
        let back: Vec<PaperNumber> = csv::Reader::from_reader(text.as_bytes())
            .deserialize()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(back, table);
        // The band stops at our last step; at 200k all three runs are there.
        let band = r.band("Toy-v5", "sa", 100_000, 200_000.0).unwrap();
        assert_eq!(band.xs, vec![0.0, 100_000.0, 200_000.0]);
        assert_eq!(band.n_runs, 3);
        assert!((band.mean[2] - 600.0).abs() < 1e-9);

        std::fs::write(&path, "env,algo\nToy,SA\n").unwrap();
        let e = Reference::load(&path).unwrap_err().to_string();
        assert!(
            e.contains("return_last20_mean") || e.contains("\"run\""),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The workspace this crate sits in (`crates/report`).
    fn workspace_root() -> PathBuf {
        let here = Path::new(env!("CARGO_MANIFEST_DIR"));
        here.parent().and_then(Path::parent).unwrap().to_path_buf()
    }

    #[test]
    fn reference_argument_resolves_the_word_paper_to_the_shipped_files() {
        let root = Path::new("/some/checkout");
        assert_eq!(
            Shipped::Mujoco.path_in(root),
            root.join("crates/report/data/reference/sa_paper_mujoco_curves.csv.gz")
        );
        assert_eq!(
            Shipped::Transfer.path_in(root),
            root.join("crates/report/data/reference/sa_paper_transfer_curves.csv.gz")
        );
        let here = workspace_root();
        for kind in [Shipped::Mujoco, Shipped::Transfer] {
            assert_eq!(
                resolve(Path::new("paper"), kind, &here).unwrap(),
                kind.path_in(&here)
            );
            assert_eq!(kind.path(), kind.path_in(&here));
            // This checkout ships both files.
            assert!(
                kind.path().is_file(),
                "{} is missing",
                kind.path().display()
            );
        }
        // Anything else is a path; relative ones are from the current directory.
        assert_eq!(
            resolve(Path::new("/x/paper"), Shipped::Mujoco, root).unwrap(),
            Path::new("/x/paper")
        );
        assert_eq!(
            resolve(Path::new("ref.csv.gz"), Shipped::Mujoco, root).unwrap(),
            std::env::current_dir().unwrap().join("ref.csv.gz")
        );
    }

    #[test]
    fn gzip_reference_is_read_and_bad_files_are_refused() {
        use std::io::Write;
        let dir = std::env::temp_dir().join(format!("sa-report-ref-gz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let csv = "env,algorithm,variant,run,step,return_last20_mean,episodes\n\
                   Toy-v2,PPO,,0,0,1,0\nToy-v2,PPO,,0,1000000,5,9\n";
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        gz.write_all(csv.as_bytes()).unwrap();
        let gz = gz.finish().unwrap();
        let path = dir.join("ref.csv.gz");
        std::fs::write(&path, &gz).unwrap();
        let r = Reference::load(&path).unwrap();
        assert_eq!(
            at_step(r.runs("Toy", "ppo").unwrap(), 1e6),
            Some((1, 5.0, 0.0))
        );
        assert_eq!(r.source, path.display().to_string());

        // Truncated gzip: an error naming the file.
        std::fs::write(&path, &gz[..gz.len() / 2]).unwrap();
        let e = format!("{:#}", Reference::load(&path).unwrap_err());
        assert!(e.contains("ref.csv.gz"), "{e}");
        // Missing file, shipped or not.
        let e = format!("{:#}", Reference::load(&dir.join("none.csv")).unwrap_err());
        assert!(e.contains("cannot open the reference curves"), "{e}");
        let missing = Shipped::Mujoco.path_in(&dir);
        let e = format!("{:#}", Reference::load(&missing).unwrap_err());
        assert!(e.contains("shipped with the repository"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The shipped gzip holds the data `crates/report/data/paper_1m.csv` was computed from (by
    /// `cargo xtask paper-table` over the uncompressed file): the table regenerates byte for byte.
    #[test]
    fn shipped_mujoco_curves_regenerate_the_embedded_paper_table() {
        let path = Shipped::Mujoco.path();
        let r = Reference::load_in(&path, &workspace_root()).unwrap();
        assert_eq!(
            r.source,
            "crates/report/data/reference/sa_paper_mujoco_curves.csv.gz"
        );
        let table = paper_table(&r, 1e6);
        assert_eq!(table, embedded_paper_table().unwrap());
        assert_eq!(
            table_csv(&table).unwrap(),
            include_str!("../../data/paper_1m.csv"),
            "crates/report/data/paper_1m.csv differs from the table of {}",
            path.display()
        );
    }

    #[test]
    fn embedded_paper_table_holds_every_published_cell() {
        let table = embedded_paper_table().unwrap();
        for env in [
            "HalfCheetah-v5",
            "Swimmer-v5",
            "rapier/Reacher-v0",
            "HumanoidStandup-v5",
        ] {
            for algo in ["sa", "ppo", "dac", "ahp", "ppoc", "oc"] {
                let p = lookup(&table, env, algo).unwrap_or_else(|| panic!("{env} {algo}"));
                assert!(p.n >= 5 && p.mean.is_finite() && p.step == 1e6);
            }
        }
    }
}
