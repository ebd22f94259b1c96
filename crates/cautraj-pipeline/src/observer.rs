//! Progress reporting without printing: the pipeline tells an [`Observer`] what it does,
//! and the caller decides what to show (the CLI draws progress bars; tests and libraries
//! pass [`Silent`]).

/// Receives the progress of a long-running stage. Every method has an empty default, so an
/// observer implements only what it shows. Called from worker threads, hence `Sync`.
pub trait Observer: Sync {
    /// A stage starts; `total` is its number of steps when they can be counted.
    fn start(&self, _stage: &str, _total: Option<u64>) {}
    /// `n` more steps of the running stage are done.
    fn advance(&self, _n: u64) {}
    /// The running stage has ended.
    fn finish(&self) {}
}

/// An observer that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Observer for Silent {}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// Records every call, to check what a stage reports.
    #[derive(Default)]
    struct Log(Mutex<Vec<String>>);
    impl Observer for Log {
        fn start(&self, stage: &str, total: Option<u64>) {
            self.0
                .lock()
                .unwrap()
                .push(format!("start {stage} {total:?}"));
        }
        fn advance(&self, n: u64) {
            self.0.lock().unwrap().push(format!("advance {n}"));
        }
    }

    #[test]
    fn defaults_do_nothing_and_overrides_are_called() {
        Silent.start("x", Some(3));
        Silent.advance(1);
        Silent.finish();
        let log = Log::default();
        let o: &dyn Observer = &log;
        o.start("truth", Some(2));
        o.advance(2);
        o.finish();
        assert_eq!(*log.0.lock().unwrap(), ["start truth Some(2)", "advance 2"]);
    }
}
