//! The SA authors' transfer runs (the paper's Figure 5): which of their cells is which of our
//! algorithms, which of their pairs is which of our `(env, then_env)`, and their numbers at the
//! end of each task (`crates/report/data/paper_transfer.csv`, embedded).
//!
//! Their transfer file is keyed by pair (`cheetah-run->backward`: domain, first task, `->`,
//! second task). Its OC runs come in two worker counts, kept apart here: `OC` is the 4-worker
//! runs (the setting of our `oc`), `OC16w` the 16-worker ones, and `IOPG` the runs that the
//! paper's Figure 5 draws under the name "OC" (its plotting script labels IOPG so).

use anyhow::Result;

use super::{PaperNumber, Reference, Shipped, paper_label, paper_table};

/// The embedded table of the authors' transfer numbers, relative to the workspace root.
pub const TRANSFER_TABLE: &str = "crates/report/data/paper_transfer.csv";

/// Where the first task ends and where the second ends (the authors' runs: 1M + 1M).
pub const TASK_ENDS: [f64; 2] = [1e6, 2e6];

/// The cell of a transfer-file row: its algorithm, with the 16-worker OC runs apart.
pub(super) fn cell_label<'a>(algorithm: &'a str, variant: &str) -> &'a str {
    match (algorithm, variant) {
        ("OC", "workers16") => "OC16w",
        _ => algorithm,
    }
}

/// The authors' name of the pair that trains on `env` and then on `then_env`, for the DeepMind
/// Control Suite ids of one domain: `dmc/cheetah-run` then `dmc/cheetah-backward` is
/// `cheetah-run->backward`. None for anything else (the rapier pair has no published runs).
pub fn pair_key(env: &str, then_env: &str) -> Option<String> {
    let first = env.strip_prefix("dmc/")?;
    let (domain, _) = first.split_once('-')?;
    let (then_domain, then_task) = then_env.strip_prefix("dmc/")?.split_once('-')?;
    (domain == then_domain).then(|| format!("{first}->{then_task}"))
}

/// The authors' numbers of every (pair, cell) at the end of each task ([`TASK_ENDS`]): the
/// paper's statistic over the runs that reached the step, as [`paper_table`] computes it.
pub fn transfer_table(reference: &Reference) -> Vec<PaperNumber> {
    TASK_ENDS
        .iter()
        .flat_map(|&step| paper_table(reference, step))
        .collect()
}

/// The embedded table ([`TRANSFER_TABLE`]).
pub fn embedded_transfer_table() -> Result<Vec<PaperNumber>> {
    super::parse_table(
        include_str!("../../data/paper_transfer.csv"),
        TRANSFER_TABLE,
        "cargo xtask paper-table --transfer",
    )
}

/// The authors' transfer numbers and where they came from: from `reference` when it is a
/// transfer file, else the embedded table.
pub fn transfer_numbers(reference: Option<&Reference>) -> Result<(Vec<PaperNumber>, String)> {
    Ok(match reference.filter(|r| r.pairs) {
        Some(r) => (
            transfer_table(r),
            format!("computed from `{}` at 1M and 2M steps", r.source),
        ),
        None => (
            embedded_transfer_table()?,
            format!(
                "`{TRANSFER_TABLE}`, computed from the authors' logs (`{}/{}`) by \
                 `cargo xtask paper-table --transfer`",
                super::SHIPPED_DIR,
                Shipped::Transfer.file_name()
            ),
        ),
    })
}

/// The authors' number for `algo` (our name) on `pair` at `step`.
pub fn lookup_at<'a>(
    table: &'a [PaperNumber],
    pair: &str,
    algo: &str,
    step: f64,
) -> Option<&'a PaperNumber> {
    let label = paper_label(algo)?;
    table
        .iter()
        .find(|p| p.step == step && p.env == pair && p.algorithm == label)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::table_csv;

    #[test]
    fn pairs_are_named_as_the_authors_name_them() {
        assert_eq!(
            pair_key("dmc/cheetah-run", "dmc/cheetah-backward").as_deref(),
            Some("cheetah-run->backward")
        );
        assert_eq!(
            pair_key("dmc/cartpole-balance", "dmc/cartpole-balance_sparse").as_deref(),
            Some("cartpole-balance->balance_sparse")
        );
        assert_eq!(
            pair_key("dmc/walker-squat", "dmc/walker-stand").as_deref(),
            Some("walker-squat->stand")
        );
        assert_eq!(pair_key("dmc/walker-walk", "dmc/cheetah-run"), None);
        assert_eq!(
            pair_key("rapier/HalfCheetah-v0", "rapier/HalfCheetahBackward-v0"),
            None
        );
    }

    /// The shipped transfer curves regenerate the embedded table byte for byte, and it holds
    /// every algorithm on every pair at the end of both tasks.
    #[test]
    fn shipped_transfer_curves_regenerate_the_embedded_transfer_table() {
        let path = Shipped::Transfer.path();
        let r = Reference::load(&path).unwrap();
        assert!(r.pairs);
        let table = transfer_table(&r);
        assert_eq!(
            table_csv(&table).unwrap(),
            include_str!("../../data/paper_transfer.csv"),
            "crates/report/data/paper_transfer.csv differs from the table of {}",
            path.display()
        );
        let embedded = embedded_transfer_table().unwrap();
        for pair in [
            "cartpole-balance->balance_sparse",
            "reacher-easy->hard",
            "cheetah-run->backward",
            "fish-upright->downleft",
            "walker-squat->stand",
            "walker-walk->backward",
        ] {
            for algo in ["sa", "ppo", "dac", "ahp", "ppoc", "oc"] {
                for step in TASK_ENDS {
                    let p = lookup_at(&embedded, pair, algo, step)
                        .unwrap_or_else(|| panic!("{pair} {algo} {step}"));
                    assert!(p.n >= 3 && (0.0..=1000.0).contains(&p.mean), "{p:?}");
                }
            }
            // The 16-worker OC runs and IOPG are cells of their own.
            for label in ["OC16w", "IOPG"] {
                assert!(
                    embedded
                        .iter()
                        .any(|p| p.env == pair && p.algorithm == label)
                );
            }
        }
    }
}
