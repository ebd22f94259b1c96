//! Keeping the threads of the rayon pool awake through a long run of short parallel
//! sections (the trees of a boosted ensemble).
//!
//! A rayon worker that finds no work for a few tens of microseconds goes to sleep, and
//! waking it costs about as much again. Growing a boosted tree alternates short sequential
//! steps with parallel sections of 10–200 µs, so a sleeping second thread would mostly be
//! woken too late to help. Helpers that poll for work instead keep it available, as
//! OpenMP's spinning threads do.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// A helper that has found no work for this long returns its thread to the pool (e.g.
/// while the caller runs a long sequential step, or when the machine is loaded and the
/// thread that feeds it is not running); [`Awake::keep`] starts a new one.
const IDLE_LIMIT: Duration = Duration::from_millis(1);

struct State {
    done: AtomicBool,
    running: AtomicUsize,
    helpers: usize,
    /// The pool thread that runs the caller's closure.
    owner: Option<usize>,
}

/// Handle passed to the closure of [`with_pool_awake`].
pub(crate) struct Awake<'a, 's> {
    scope: Option<&'a rayon::Scope<'s>>,
    state: &'s State,
}

impl Awake<'_, '_> {
    /// Makes sure that the pool's other threads poll for work (call before a run of short
    /// parallel sections, e.g. once per boosting round). Cheap when they already do.
    pub(crate) fn keep(&self) {
        let Some(scope) = self.scope else {
            return;
        };
        let st = self.state;
        while st.running.load(Ordering::Acquire) < st.helpers {
            st.running.fetch_add(1, Ordering::AcqRel);
            scope.spawn(move |_| help(st));
        }
    }
}

/// Runs `f` on the current rayon pool; while `f` runs, [`Awake::keep`] has the pool's
/// other threads poll for work instead of sleeping. When called from inside the pool (which
/// is then presumably busy with other work) or with one thread, `f` simply runs and `keep`
/// does nothing. Scheduling only: `f` computes what it computes anyway.
pub(crate) fn with_pool_awake<T: Send>(f: impl FnOnce(&Awake<'_, '_>) -> T + Send) -> T {
    let helpers = rayon::current_num_threads().saturating_sub(1);
    let mut state = State {
        done: AtomicBool::new(false),
        running: AtomicUsize::new(0),
        helpers,
        owner: None,
    };
    if helpers == 0 || rayon::current_thread_index().is_some() {
        return f(&Awake {
            scope: None,
            state: &state,
        });
    }
    rayon::scope(|s| {
        state.owner = rayon::current_thread_index();
        let state = &state;
        let out = f(&Awake {
            scope: Some(s),
            state,
        });
        state.done.store(true, Ordering::Release);
        out
    })
}

/// Runs the pool's pending jobs until the caller is done or no job has come for
/// [`IDLE_LIMIT`]. On the thread that runs the caller's closure (which may pick up a
/// helper while it waits for a job of its own) it returns at once.
fn help(st: &State) {
    if rayon::current_thread_index() != st.owner {
        let mut last = Instant::now();
        while !st.done.load(Ordering::Acquire) {
            match rayon::yield_now() {
                Some(rayon::Yield::Executed) => last = Instant::now(),
                _ if last.elapsed() > IDLE_LIMIT => break,
                _ => std::thread::yield_now(),
            }
        }
    }
    st.running.fetch_sub(1, Ordering::AcqRel);
}
