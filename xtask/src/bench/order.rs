//! The order of a bench's training runs. Every (entry, backend, build) runs once per repeat,
//! one at a time. Odd repeats take them in the listed order (the entries, then the backends,
//! then the builds: the current one, then `--baseline-bin`'s), even repeats in the reverse
//! order. This VM's speed drifts within minutes (docs/benchmarks.md); with the order
//! reversed every second repeat, a steady drift over an even number of repeats favours
//! neither build, nor the first skill count of `--skills` over the last.

/// One run: its repeat (from 1) and the indices of its entry, backend and build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Slot {
    pub repeat: u32,
    pub entry: usize,
    pub backend: usize,
    pub build: usize,
}

/// Every run of `repeats` repeats of `entries` x `backends` x `builds`, in the order they run.
pub fn schedule(repeats: u32, entries: usize, backends: usize, builds: usize) -> Vec<Slot> {
    let mut out = Vec::with_capacity(repeats as usize * entries * backends * builds);
    for repeat in 1..=repeats {
        let mut one: Vec<Slot> = (0..entries)
            .flat_map(|entry| (0..backends).map(move |backend| (entry, backend)))
            .flat_map(|(entry, backend)| {
                (0..builds).map(move |build| Slot {
                    repeat,
                    entry,
                    backend,
                    build,
                })
            })
            .collect();
        if repeat % 2 == 0 {
            one.reverse();
        }
        out.extend(one);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_second_repeat_runs_in_the_reverse_order() {
        let s = schedule(2, 2, 1, 2);
        let order: Vec<(u32, usize, usize)> =
            s.iter().map(|s| (s.repeat, s.entry, s.build)).collect();
        assert_eq!(
            order,
            [
                (1, 0, 0),
                (1, 0, 1),
                (1, 1, 0),
                (1, 1, 1),
                (2, 1, 1),
                (2, 1, 0),
                (2, 0, 1),
                (2, 0, 0),
            ]
        );
        // Every (entry, backend, build) once per repeat.
        let s = schedule(3, 3, 2, 2);
        assert_eq!(s.len(), 36);
        for r in 1..=3 {
            let mut mine: Vec<_> = s
                .iter()
                .filter(|s| s.repeat == r)
                .map(|s| (s.entry, s.backend, s.build))
                .collect();
            mine.sort_unstable();
            mine.dedup();
            assert_eq!(mine.len(), 12);
        }
        assert!(schedule(0, 3, 1, 1).is_empty());
    }
}
