//! A clean stop on SIGINT, SIGTERM and SIGHUP (a closed terminal or ssh connection): the first
//! signal asks the training loop to finish its iteration, checkpoint and exit; a second one exits
//! at once.

use std::sync::Arc;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

/// Whether a stop was asked for, and by which signal.
pub struct StopRequest {
    flag: Arc<AtomicBool>,
    signal: Arc<AtomicI32>,
}

impl StopRequest {
    /// The signal that asked to stop, if one did.
    pub fn signal(&self) -> Option<i32> {
        self.flag
            .load(Ordering::SeqCst)
            .then(|| self.signal.load(Ordering::SeqCst))
    }
}

/// The signal's name, for messages.
pub fn name(signal: i32) -> &'static str {
    match signal {
        signal_hook::consts::SIGINT => "SIGINT",
        signal_hook::consts::SIGTERM => "SIGTERM",
        signal_hook::consts::SIGHUP => "SIGHUP",
        _ => "a signal",
    }
}

/// The signals that stop a run cleanly.
pub const STOPPING: [i32; 3] = [
    signal_hook::consts::SIGINT,
    signal_hook::consts::SIGTERM,
    signal_hook::consts::SIGHUP,
];

/// Install the handlers (once per process) and return the request they set.
pub fn install() -> Result<&'static StopRequest, String> {
    static STOP: OnceLock<Result<StopRequest, String>> = OnceLock::new();
    STOP.get_or_init(|| register().map_err(|e| format!("installing signal handlers: {e}")))
        .as_ref()
        .map_err(Clone::clone)
}

fn register() -> std::io::Result<StopRequest> {
    let flag = Arc::new(AtomicBool::new(false));
    let signal = Arc::new(AtomicI32::new(0));
    for sig in STOPPING {
        // Registered first, so it sees the flag as the earlier signal left it: a second
        // signal exits at once with the shell's code for it.
        signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&flag))?;
        let which = Arc::clone(&signal);
        // SAFETY: the action only stores to an atomic, which is async-signal-safe.
        unsafe {
            signal_hook::low_level::register(sig, move || which.store(sig, Ordering::SeqCst))?;
        }
        signal_hook::flag::register(sig, Arc::clone(&flag))?;
    }
    Ok(StopRequest { flag, signal })
}
