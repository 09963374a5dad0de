//! Fuzzing of every reader of outside bytes, on the stable toolchain: tree.json, the postcard
//! tree blob, wire frames (the firmware's controller and the host's decoder), checkpoints,
//! config.json, start-state files and the gymnasium bridge's replies.
//!
//! Each reader ([`targets`]) gets arbitrary bytes and structure-aware mutations of valid inputs
//! ([`mutate`]); [`runner`] counts what it accepts and rejects, catches every panic, times every
//! input against a hang bound and measures every input's peak allocation with the counting
//! allocator ([`counting`], installed here for the binary and the tests alike) against the
//! reader's stated bound. `cargo run --release -p dtpo-fuzz -- --inputs 1000000` is the full run;
//! the tests run a short slice of each reader.

pub mod counting;
pub mod mutate;
pub mod runner;
pub mod targets;

#[global_allocator]
static ALLOCATOR: counting::Counting = counting::Counting;

#[cfg(test)]
mod tests {
    use super::runner::{self, Settings};
    use super::targets;
    use proptest::prelude::*;
    use std::sync::OnceLock;
    use std::time::Duration;

    fn readers() -> &'static [Box<dyn targets::Reader>] {
        static READERS: OnceLock<Vec<Box<dyn targets::Reader>>> = OnceLock::new();
        READERS.get_or_init(targets::all)
    }

    /// A short slice of every reader: no panic, no input over a second, none over its bound.
    #[test]
    fn a_short_slice_of_every_reader_is_clean() {
        let mut reports = Vec::new();
        for reader in readers() {
            let inputs = if reader.name() == "checkpoint" { 1500 } else { 3000 };
            let settings = Settings {
                inputs,
                seed: 0x22,
                hang: Duration::from_secs(1),
                only: None,
            };
            reports.push(runner::run(reader.as_ref(), settings));
        }
        let dirty: String = reports
            .iter()
            .filter(|r| !r.clean())
            .map(|r| runner::findings(r, 0x22))
            .collect();
        assert!(dirty.is_empty(), "{}\n{dirty}", runner::table(&reports));
        for r in &reports {
            // every reader accepts some inputs and refuses others: the mutations reach both paths
            assert!(r.accepted > 0 && r.rejected > 0, "{}", runner::table(&reports));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

        /// Plain arbitrary bytes, shrunk by proptest on a failure.
        #[test]
        fn arbitrary_bytes_are_refused_or_read_never_panic(
            which in 0..8usize,
            bytes in proptest::collection::vec(any::<u8>(), 0..600),
        ) {
            let reader = &readers()[which];
            let _ = reader.read(&bytes, usize::MAX);
        }
    }
}
