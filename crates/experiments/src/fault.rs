//! Named points in the training loop where a test can stop a real `sa train` process, to kill
//! it there with a real signal (`docs/reliability.md`).
//!
//! `SA_FAULT_PAUSE_AT=NAME[:N]` makes the process pause forever at the `N`-th arrival (default
//! 1) at point `NAME`, after creating the file `$SA_FAULT_MARKER` (if set) so that the test
//! knows it is there. Unset, a point costs one environment lookup, made once per process.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

struct Pause {
    name: String,
    nth: u64,
    marker: Option<std::path::PathBuf>,
}

fn armed() -> Option<&'static Pause> {
    static PAUSE: OnceLock<Option<Pause>> = OnceLock::new();
    PAUSE
        .get_or_init(|| {
            let spec = std::env::var("SA_FAULT_PAUSE_AT").ok()?;
            let (name, nth) = match spec.split_once(':') {
                Some((n, k)) => (n.to_string(), k.parse().ok()?),
                None => (spec, 1),
            };
            Some(Pause {
                name,
                nth,
                marker: std::env::var_os("SA_FAULT_MARKER").map(Into::into),
            })
        })
        .as_ref()
}

/// Mark point `name`; pauses here if a test asked for it.
pub fn point(name: &str) {
    static SEEN: AtomicU64 = AtomicU64::new(0);
    let Some(p) = armed() else { return };
    if p.name != name || SEEN.fetch_add(1, Ordering::SeqCst) + 1 != p.nth {
        return;
    }
    eprintln!(
        "fault point `{name}` #{} reached: pausing until killed",
        p.nth
    );
    if let Some(m) = &p.marker {
        let _ = std::fs::write(m, name);
    }
    loop {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}
