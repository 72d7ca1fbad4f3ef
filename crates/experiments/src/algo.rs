//! The algorithms `sa train --algo` knows, as a type: an unknown name is an error where it is
//! parsed, never a fallback. Defined in `sa-run` (the report and xtask know them too).

pub use sa_run::algo::{Algo, UnknownAlgo};
