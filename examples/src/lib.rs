//! Runnable examples: `cargo run -p sa-examples --example train_sa_pendulum`.
