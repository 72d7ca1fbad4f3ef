//! Progress: a bar on a terminal, plain `tracing` lines otherwise.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

pub struct Progress {
    bar: Option<ProgressBar>,
    last_log: Instant,
    total: u64,
}

impl Progress {
    pub fn new(total: u64, start: u64) -> Self {
        // The bar is drawn on stderr, so stderr's terminal decides (`2> log` gets log lines).
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{bar:30} {pos}/{len} steps  {msg}  [{elapsed_precise} < {eta_precise}]",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b.set_position(start);
            b
        });
        Self {
            bar,
            last_log: Instant::now(),
            total,
        }
    }

    pub fn update(&mut self, step: u64, sps: f64, recent_return: Option<f64>) {
        let ret = recent_return.map_or("n/a".to_string(), |r| format!("{r:.1}"));
        match &self.bar {
            Some(b) => {
                b.set_position(step);
                b.set_message(format!("{sps:.0} SPS  return {ret}"));
            }
            None => {
                if self.last_log.elapsed() >= Duration::from_secs(10) || step >= self.total {
                    let eta = if sps > 0.0 {
                        (self.total.saturating_sub(step)) as f64 / sps
                    } else {
                        0.0
                    };
                    tracing::info!(
                        "step {step}/{} | {sps:.0} SPS | recent return {ret} | ETA {eta:.0}s",
                        self.total
                    );
                    self.last_log = Instant::now();
                }
            }
        }
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}
