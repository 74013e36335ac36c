//! The one place that chooses between rayon, the step loop's team (below) and the serial
//! loop. Every parallel loop writes to its own output slot, so all paths compute the same
//! numbers in the same order.

/// Smallest piece of a loop one rayon task takes: splitting finer costs more in scheduling
/// than the per-element work (a few ns) gains.
#[cfg(feature = "parallel")]
const MIN_LEN: usize = 4096;

/// [`MIN_LEN`] while the step loop's team (below) runs the loops: its workers spin, so a
/// loop starts on them in well under a microsecond, where waking a rayon worker took tens.
#[cfg(feature = "parallel")]
const TEAM_MIN_LEN: usize = 1024;

/// The smallest piece worth a task now (see [`MIN_LEN`], [`TEAM_MIN_LEN`]).
#[cfg(feature = "parallel")]
#[inline]
fn min_len() -> usize {
    if team::leading() {
        TEAM_MIN_LEN
    } else {
        MIN_LEN
    }
}

/// `out[i] = f(i)` for every `i`, in parallel with the `parallel` feature.
#[inline]
pub(crate) fn fill<T: Send, F>(out: &mut [T], f: F)
where
    F: Fn(usize) -> T + Sync + Send,
{
    update(out, |i, o| *o = f(i));
}

/// `f(i, &mut out[i])` for every `i`.
#[inline]
pub(crate) fn update<T: Send, F>(out: &mut [T], f: F)
where
    F: Fn(usize, &mut T) + Sync + Send,
{
    update_heavy(out, 1, f);
}

/// `out[i] = f(i)` for every `i`, for elements about `weight` times the work of [`fill`]'s
/// (a few ns): split across threads from 2 × 4096 / `weight` elements on (2 × 1024 / `weight`
/// while the step loop's team runs the loops).
#[inline]
pub(crate) fn fill_heavy<T: Send, F>(out: &mut [T], weight: usize, f: F)
where
    F: Fn(usize) -> T + Sync + Send,
{
    update_heavy(out, weight, |i, o| *o = f(i));
}

/// [`update`] for elements about `weight` times heavier.
#[inline]
pub(crate) fn update_heavy<T: Send, F>(out: &mut [T], weight: usize, f: F)
where
    F: Fn(usize, &mut T) + Sync + Send,
{
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        let threads = rayon::current_num_threads();
        let min_len = (min_len() / weight.max(1)).max(1);
        if out.len() >= 2 * min_len && threads > 1 {
            // ~8 pieces per thread, claimed in any order, so the threads finish together;
            // not below min_len / 8 (a few µs of elements), so that claiming one stays cheap
            let piece = (min_len / 8).max(1).max(out.len().div_ceil(8 * threads));
            let len = out.len();
            let base = Shared(out.as_mut_ptr());
            let ran = team::run(len.div_ceil(piece), &|t| {
                for i in t * piece..((t + 1) * piece).min(len) {
                    // SAFETY: the pieces are disjoint and each task runs once
                    f(i, unsafe { &mut *base.at(i) });
                }
            });
            if !ran {
                out.par_iter_mut().with_min_len(min_len).enumerate().for_each(|(i, o)| f(i, o));
            }
            return;
        }
    }
    let _ = weight;
    for (i, o) in out.iter_mut().enumerate() {
        f(i, o);
    }
}

/// Elements per block of [`sum`], [`sums`] and [`max`]; every sum over particles of a step
/// (the ledger's, the schedules' block sums) groups by it, so that they are the same numbers.
pub(crate) const BLOCK: usize = 4096;

/// Sum of `f(i)` over `0..n` in a fixed order (blocks of [`BLOCK`] summed in index order), so
/// the result does not depend on the thread count.
pub(crate) fn sum<F>(n: usize, f: F) -> f64
where
    F: Fn(usize) -> f64 + Sync + Send,
{
    sums(n, |i| [f(i)])[0]
}

/// [`sum`] of each component of `f(i)`, in one pass.
pub(crate) fn sums<const N: usize, F>(n: usize, f: F) -> [f64; N]
where
    F: Fn(usize) -> [f64; N] + Sync + Send,
{
    const B: usize = BLOCK;
    let nb = n.div_ceil(B);
    let mut partial = vec![[0.0; N]; nb];
    if few_blocks(n) {
        // fewer blocks than threads (a few thousand particles: one block, the sum ran on one
        // thread): the terms on every thread, then each block's sum in index order, the same
        // additions as below
        let mut terms = vec![[0.0; N]; n];
        fill(&mut terms, &f);
        for (b, p) in partial.iter_mut().enumerate() {
            for x in &terms[b * B..((b + 1) * B).min(n)] {
                for k in 0..N {
                    p[k] += x[k];
                }
            }
        }
    } else {
        // (a block is B elements of a few ns: a task each)
        fill_heavy(&mut partial, B, |b| {
            let mut s = [0.0; N];
            for i in b * B..((b + 1) * B).min(n) {
                let x = f(i);
                for k in 0..N {
                    s[k] += x[k];
                }
            }
            s
        });
    }
    std::array::from_fn(|k| partial.iter().map(|p| p[k]).sum())
}

/// Whether a blocked reduction over `n` elements has fewer [`BLOCK`]s than threads, though
/// enough elements for the team to share.
#[inline]
fn few_blocks(n: usize) -> bool {
    #[cfg(feature = "parallel")]
    {
        let t = threads();
        t > 1 && n.div_ceil(BLOCK) < t && n >= 2 * min_len() && team::leading()
    }
    #[cfg(not(feature = "parallel"))]
    {
        let _ = n;
        false
    }
}

/// Maximum of `f(i)` over `0..n` (0 for n = 0); exact, so order does not matter.
pub(crate) fn max<F>(n: usize, f: F) -> f64
where
    F: Fn(usize) -> f64 + Sync + Send,
{
    // (exact: any blocks will do; as many as the threads when the elements are few)
    let b = if few_blocks(n) { n.div_ceil(threads()) } else { BLOCK };
    let nb = n.div_ceil(b);
    let mut partial = vec![0.0f64; nb];
    update_heavy(&mut partial, b, |k, s| {
        for i in k * b..((k + 1) * b).min(n) {
            *s = s.max(f(i));
        }
    });
    partial.iter().cloned().fold(0.0, f64::max)
}

/// Runs `f` on a worker thread of the pool (the caller waits), with the pool's other workers
/// as its team (see [`team`]) until it returns. The step loop runs there: its serial parts
/// do not compete with spinning workers for the cores, and its parallel loops start at once
/// on every core.
pub(crate) fn on_worker<R: Send, F: FnOnce() -> R + Send>(f: F) -> R {
    #[cfg(feature = "parallel")]
    {
        if rayon::current_num_threads() > 1 && team::free() {
            return rayon::scope(|s| team::lead(s, f));
        }
    }
    f()
}

/// Whether a loop over `work` elements of a few nanoseconds each is worth splitting across
/// threads (waking a sleeping worker costs tens of microseconds; callers weigh heavier or
/// lighter elements into `work`).
#[inline]
pub(crate) fn worth(work: usize) -> bool {
    #[cfg(feature = "parallel")]
    {
        work >= 2 * MIN_LEN && rayon::current_num_threads() > 1
    }
    #[cfg(not(feature = "parallel"))]
    {
        let _ = work;
        false
    }
}

/// Elements per block of a blocked loop over `n` elements whose blocks hold at most `max`:
/// `max` on one thread; on several, small enough for ~4 blocks a thread (not below 128), so
/// that the threads share the loop evenly (2,197 spheres in blocks of 1,024 left a second
/// thread 149 of them). The blocked loops join their blocks in order, so their results do
/// not depend on it.
pub(crate) fn chunk_len(n: usize, max: usize) -> usize {
    let t = threads();
    if t <= 1 {
        max
    } else {
        n.div_ceil(4 * t).clamp(128.min(max), max)
    }
}

/// Threads of the pool (1 without the `parallel` feature).
pub(crate) fn threads() -> usize {
    #[cfg(feature = "parallel")]
    {
        rayon::current_num_threads()
    }
    #[cfg(not(feature = "parallel"))]
    {
        1
    }
}

/// `f(range, &mut out[range], parts[..][range])` for consecutive ranges of `block` elements
/// (the last one shorter), split across threads as [`update_heavy`] splits its elements
/// (`weight` as there); each of `parts` (at most `K`) is as long as `out`. A loop over a block
/// inside `f` runs one kernel over many elements, where a call per element would decide
/// what to run anew each time. Returns the maximum of `f`'s results, each ≥ 0 or NaN (NaN if
/// any is: exact, so the order does not matter).
pub(crate) fn blocks_with_parts<T: Send, const K: usize, F>(out: &mut [T], parts: &mut [Vec<T>], block: usize, weight: usize, f: F) -> f64
where
    F: Fn(std::ops::Range<usize>, &mut [T], &mut [&mut [T]]) -> f64 + Sync + Send,
{
    assert!(parts.len() <= K && parts.iter().all(|p| p.len() == out.len()) && block > 0);
    let (len, np) = (out.len(), parts.len());
    // (arrays, not Vecs: the force pass runs every step and allocates nothing)
    let base = Shared(out.as_mut_ptr());
    let ptrs: [Shared<T>; K] = std::array::from_fn(|q| Shared(parts.get_mut(q).map_or(std::ptr::null_mut(), |p| p.as_mut_ptr())));
    // (the bits of values ≥ 0 order as the values, and NaN's above +∞'s)
    let bits = |x: f64| if x.is_nan() { f64::NAN.to_bits() } else { (x + 0.0).to_bits() };
    // the elements [a, b) of a piece, block by block; the largest result's bits
    let piece_run = |a: usize, b: usize| -> u64 {
        let (mut s, mut most) = (a, 0u64);
        while s < b {
            let e = (s + block).min(b);
            // SAFETY: the pieces are disjoint, each runs once, and e ≤ len (the length of out
            // and of each part, asserted above)
            let o = unsafe { std::slice::from_raw_parts_mut(base.at(s), e - s) };
            let mut ps: [&mut [T]; K] =
                std::array::from_fn(|q| if q < np { unsafe { std::slice::from_raw_parts_mut(ptrs[q].at(s), e - s) } } else { &mut [] });
            most = most.max(bits(f(s..e, o, &mut ps[..np])));
            s = e;
        }
        most
    };
    #[cfg(feature = "parallel")]
    {
        let threads = rayon::current_num_threads();
        let min_len = (min_len() / weight.max(1)).max(1);
        if len >= 2 * min_len && threads > 1 {
            // as update_heavy's pieces, in whole blocks
            let piece = (min_len / 8).max(1).max(len.div_ceil(8 * threads)).div_ceil(block) * block;
            let tasks = len.div_ceil(piece);
            let most = std::sync::atomic::AtomicU64::new(0);
            let task = |t: usize| {
                most.fetch_max(piece_run(t * piece, ((t + 1) * piece).min(len)), std::sync::atomic::Ordering::Relaxed);
            };
            if !team::run(tasks, &task) {
                use rayon::prelude::*;
                (0..tasks).into_par_iter().for_each(task);
            }
            return f64::from_bits(most.into_inner());
        }
    }
    let _ = weight;
    f64::from_bits(piece_run(0, len))
}

/// `f(k, &mut out[k])` for every block `k`, one task per block, in parallel when the blocks
/// hold `work` elements in all and that is [`worth`] it.
pub(crate) fn update_blocks<T: Send, F>(out: &mut [T], work: usize, f: F)
where
    F: Fn(usize, &mut T) + Sync + Send,
{
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        if worth(work) && out.len() > 1 {
            let base = Shared(out.as_mut_ptr());
            // SAFETY: each task k runs once and alone touches out[k]
            if !team::run(out.len(), &|k| f(k, unsafe { &mut *base.at(k) })) {
                out.par_iter_mut().enumerate().for_each(|(k, o)| f(k, o));
            }
            return;
        }
    }
    let _ = work;
    for (k, o) in out.iter_mut().enumerate() {
        f(k, o);
    }
}

/// `out[k] = f(k)` for every block `k`, one task per block, in parallel when the blocks hold
/// `work` elements in all and that is [`worth`] it.
pub(crate) fn fill_blocks<T: Send, F>(out: &mut [T], work: usize, f: F)
where
    F: Fn(usize) -> T + Sync + Send,
{
    update_blocks(out, work, |k, o| *o = f(k));
}

/// A pointer to the elements of a slice that tasks on several threads index disjointly
/// (here, and in the solver's grouped sweeps).
pub(crate) struct Shared<T>(pub(crate) *mut T);

// SAFETY: only used to hand disjoint elements to tasks (see the callers)
unsafe impl<T: Send> Send for Shared<T> {}
unsafe impl<T: Send> Sync for Shared<T> {}

impl<T> Shared<T> {
    /// The address of element `i` (a method, so that closures capture the whole wrapper).
    #[inline(always)]
    pub(crate) fn at(&self, i: usize) -> *mut T {
        // SAFETY: callers pass indices inside the slice
        unsafe { self.0.add(i) }
    }
}

/// A team that waits actively, as an OpenMP team does: while [`on_worker`] runs the step
/// loop, the pool's other workers spin on a task counter instead of sleeping between the
/// loops. rayon's idle workers fall asleep after a few microseconds, and the loops of a step
/// are tens of microseconds apart: each loop then began by waking a worker (a futex call,
/// and on a virtual machine an interrupt to a halted virtual CPU, tens of microseconds) and
/// often ended waiting, asleep, for the last piece. Tasks are claimed from one counter
/// (dynamic, in any order); each writes only its own outputs, so results do not depend on
/// who ran what.
#[cfg(feature = "parallel")]
mod team {
    use std::cell::Cell;
    use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
    use std::sync::{Arc, Mutex};

    /// Bits of the task count and of the next task index in [`Team::next`] (the epoch above).
    const BITS: u32 = 18;
    const MASK: u64 = (1 << BITS) - 1;

    /// The loop being run: its body, and the epoch it was published under.
    struct Job {
        epoch: u64,
        body: *const (dyn Fn(usize) + Sync),
    }
    // SAFETY: the body is Sync and outlives every call made through it (see `run`)
    unsafe impl Send for Job {}

    pub(super) struct Team {
        /// epoch (upper bits) | task count | next task index.
        next: AtomicU64,
        job: Mutex<Job>,
        finished: AtomicUsize,
        panicked: AtomicBool,
        quit: AtomicBool,
    }

    thread_local! {
        /// The team this thread leads, while it is not inside one of its tasks.
        static LEADS: Cell<*const Team> = const { Cell::new(std::ptr::null()) };
        /// Whether this thread leads or helps a team now.
        static BUSY: Cell<bool> = const { Cell::new(false) };
    }

    /// Whether this thread is free to lead a team (it neither leads nor helps one).
    pub(super) fn free() -> bool {
        !BUSY.with(|b| b.get())
    }

    /// Whether this thread leads a team now (outside the team's tasks).
    pub(super) fn leading() -> bool {
        !LEADS.with(|l| l.get()).is_null()
    }

    fn empty(_: usize) {}

    /// Runs `f` with the pool's other workers helping in [`run`] until it returns.
    pub(super) fn lead<R, F: FnOnce() -> R>(s: &rayon::Scope<'_>, f: F) -> R {
        // Shared with the helpers, which may start only after `f` has returned (a short
        // `f`, such as writing a small final.csv): each holds the team until it has seen
        // `quit`. (A team on the leader's stack was gone by then, and a late helper spun
        // forever on the reused memory: `partflow run` hung at its end at 100 % CPU.)
        let team = Arc::new(Team {
            next: AtomicU64::new(0),
            job: Mutex::new(Job { epoch: 0, body: &empty as &(dyn Fn(usize) + Sync) }),
            finished: AtomicUsize::new(0),
            panicked: AtomicBool::new(false),
            quit: AtomicBool::new(false),
        });
        let me = rayon::current_thread_index();
        for _ in 1..rayon::current_num_threads() {
            let shared = Arc::clone(&team);
            s.spawn(move |_| {
                // (the leader, or a helper, may pick this up itself in a rayon wait inside a
                // task: it must not spin here, below the task)
                if rayon::current_thread_index() != me && free() {
                    BUSY.with(|b| b.set(true));
                    help(&shared);
                    BUSY.with(|b| b.set(false));
                }
            });
        }
        struct Quit<'a>(&'a Team);
        impl Drop for Quit<'_> {
            fn drop(&mut self) {
                self.0.quit.store(true, Ordering::Release);
                LEADS.with(|l| l.set(std::ptr::null()));
                BUSY.with(|b| b.set(false));
            }
        }
        let _quit = Quit(&team);
        LEADS.with(|l| l.set(Arc::as_ptr(&team)));
        BUSY.with(|b| b.set(true));
        f()
    }

    /// Runs tasks `0..n` of `body` on the team this thread leads, if it leads one (returns
    /// false otherwise: the caller runs them another way).
    pub(super) fn run(n: usize, body: &(dyn Fn(usize) + Sync)) -> bool {
        let team = LEADS.with(|l| l.get());
        if team.is_null() || n as u64 > MASK {
            return false;
        }
        // SAFETY: set by `lead`, whose frame outlives this call
        let team = unsafe { &*team };
        // nested loops inside a task run serially
        LEADS.with(|l| l.set(std::ptr::null()));
        team.finished.store(0, Ordering::Relaxed);
        let epoch = (team.next.load(Ordering::Relaxed) >> (2 * BITS)) + 1;
        {
            let mut job = team.job.lock().unwrap_or_else(|e| e.into_inner());
            // SAFETY (lifetime erased): `run` does not return before every task has finished,
            // and a helper calls `body` only after claiming a task of this epoch
            *job = Job { epoch, body: unsafe { std::mem::transmute::<&(dyn Fn(usize) + Sync), &'static (dyn Fn(usize) + Sync)>(body) } };
        }
        team.next.store((epoch << (2 * BITS)) | ((n as u64) << BITS), Ordering::Release);
        claim(team, epoch, body);
        while team.finished.load(Ordering::Acquire) < n {
            std::hint::spin_loop();
        }
        LEADS.with(|l| l.set(team));
        if team.panicked.swap(false, Ordering::Relaxed) {
            panic!("a parallel task panicked");
        }
        true
    }

    /// Claims and runs tasks of `epoch` until none is left.
    fn claim(team: &Team, epoch: u64, body: &(dyn Fn(usize) + Sync)) {
        let mut cur = team.next.load(Ordering::Acquire);
        loop {
            let (e, n, i) = (cur >> (2 * BITS), (cur >> BITS) & MASK, cur & MASK);
            if e != epoch || i >= n {
                return;
            }
            match team.next.compare_exchange_weak(cur, cur + 1, Ordering::AcqRel, Ordering::Acquire) {
                Ok(_) => {
                    if std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| body(i as usize))).is_err() {
                        team.panicked.store(true, Ordering::Relaxed);
                    }
                    team.finished.fetch_add(1, Ordering::AcqRel);
                    cur = team.next.load(Ordering::Acquire);
                }
                Err(x) => cur = x,
            }
        }
    }

    /// A helper's loop: wait (spinning) for a new epoch, run its tasks, until `quit`.
    fn help(team: &Team) {
        let mut seen = 0u64;
        let mut idle = 0u32;
        while !team.quit.load(Ordering::Acquire) {
            let epoch = team.next.load(Ordering::Acquire) >> (2 * BITS);
            if epoch == seen {
                idle = idle.wrapping_add(1);
                if idle.is_multiple_of(4096) {
                    // (an oversubscribed machine gets the core back now and then)
                    std::thread::yield_now();
                } else {
                    std::hint::spin_loop();
                }
                continue;
            }
            let body = {
                let job = team.job.lock().unwrap_or_else(|e| e.into_inner());
                if job.epoch != epoch {
                    // a newer loop was published meanwhile: look again
                    continue;
                }
                job.body
            };
            seen = epoch;
            idle = 0;
            // SAFETY: `claim` calls it only for a task of `epoch`, which is not finished, so
            // `run` of that epoch still holds the body
            claim(team, epoch, unsafe { &*body });
        }
    }
}
