//! The one place that chooses between rayon and the serial loop. Every parallel loop writes
//! to its own output slot, so both paths compute the same numbers in the same order.

/// Smallest piece of a loop one rayon task takes: splitting finer costs more in scheduling
/// than the per-element work (a few ns) gains.
#[cfg(feature = "parallel")]
const MIN_LEN: usize = 4096;

/// `out[i] = f(i)` for every `i`, in parallel with the `parallel` feature.
#[inline]
pub(crate) fn fill<T: Send, F>(out: &mut [T], f: F)
where
    F: Fn(usize) -> T + Sync + Send,
{
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        if out.len() >= 2 * MIN_LEN && rayon::current_num_threads() > 1 {
            out.par_iter_mut().with_min_len(MIN_LEN).enumerate().for_each(|(i, o)| *o = f(i));
            return;
        }
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = f(i);
    }
}

/// `f(i, &mut out[i])` for every `i`.
#[inline]
pub(crate) fn update<T: Send, F>(out: &mut [T], f: F)
where
    F: Fn(usize, &mut T) + Sync + Send,
{
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        if out.len() >= 2 * MIN_LEN && rayon::current_num_threads() > 1 {
            out.par_iter_mut().with_min_len(MIN_LEN).enumerate().for_each(|(i, o)| f(i, o));
            return;
        }
    }
    for (i, o) in out.iter_mut().enumerate() {
        f(i, o);
    }
}

/// Sum of `f(i)` over `0..n` in a fixed order (blocks of 4096 summed in index order), so the
/// result does not depend on the thread count.
pub(crate) fn sum<F>(n: usize, f: F) -> f64
where
    F: Fn(usize) -> f64 + Sync + Send,
{
    const B: usize = 4096;
    let nb = n.div_ceil(B);
    let mut partial = vec![0.0; nb];
    fill(&mut partial, |b| {
        let mut s = 0.0;
        for i in b * B..((b + 1) * B).min(n) {
            s += f(i);
        }
        s
    });
    partial.iter().sum()
}

/// Maximum of `f(i)` over `0..n` (0 for n = 0); exact, so order does not matter.
pub(crate) fn max<F>(n: usize, f: F) -> f64
where
    F: Fn(usize) -> f64 + Sync + Send,
{
    const B: usize = 4096;
    let nb = n.div_ceil(B);
    let mut partial = vec![0.0f64; nb];
    fill(&mut partial, |b| {
        let mut s = 0.0f64;
        for i in b * B..((b + 1) * B).min(n) {
            s = s.max(f(i));
        }
        s
    });
    partial.iter().cloned().fold(0.0, f64::max)
}

/// Runs `f` on a worker thread of the pool (the caller waits). The step loop runs there, so
/// its serial parts do not compete with the pool's two spinning workers for two cores, and
/// its parallel loops start from a worker, which takes its share of the work.
pub(crate) fn on_worker<R: Send, F: FnOnce() -> R + Send>(f: F) -> R {
    #[cfg(feature = "parallel")]
    {
        if rayon::current_thread_index().is_none() && rayon::current_num_threads() > 1 {
            return rayon::scope(|_| f());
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

/// `f(k, &mut out[k])` for every block `k`, one task per block, in parallel when the blocks
/// hold `work` elements in all and that is [`worth`] it.
pub(crate) fn update_blocks<T: Send, F>(out: &mut [T], work: usize, f: F)
where
    F: Fn(usize, &mut T) + Sync + Send,
{
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        if worth(work) {
            out.par_iter_mut().enumerate().for_each(|(k, o)| f(k, o));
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
