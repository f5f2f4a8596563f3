//! Thread pool with a deterministic map: results always come back in input order, and no
//! floating-point reduction is left to the scheduler (DESIGN §9).

use rayon::prelude::*;

/// Where parallel work runs: in the caller's thread (1 thread) or in a private rayon pool.
pub struct Exec {
    pool: Option<rayon::ThreadPool>,
    threads: usize,
}

impl std::fmt::Debug for Exec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Exec({} threads)", self.threads)
    }
}

impl Exec {
    /// `threads` workers (0 or 1: serial).
    pub fn new(threads: usize) -> crate::Result<Self> {
        if threads <= 1 {
            return Ok(Exec {
                pool: None,
                threads: 1,
            });
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| crate::AtomisticError::Unsupported(format!("thread pool: {e}")))?;
        Ok(Exec {
            pool: Some(pool),
            threads,
        })
    }

    /// Number of threads.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// `items.map(f)`, in parallel, results in input order.
    pub fn map<I: Send, T: Send>(&self, items: Vec<I>, f: impl Fn(I) -> T + Sync) -> Vec<T> {
        match &self.pool {
            None => items.into_iter().map(f).collect(),
            Some(p) => p.install(|| items.into_par_iter().with_max_len(1).map(&f).collect()),
        }
    }

    /// Apply `f(chunk_index, chunk)` to fixed chunks of `chunk` elements of `data`.
    pub fn for_chunks<T: Send>(
        &self,
        data: &mut [T],
        chunk: usize,
        f: impl Fn(usize, &mut [T]) + Sync,
    ) {
        match &self.pool {
            None => data
                .chunks_mut(chunk)
                .enumerate()
                .for_each(|(c, d)| f(c, d)),
            Some(p) => p.install(|| {
                data.par_chunks_mut(chunk)
                    .enumerate()
                    .for_each(|(c, d)| f(c, d))
            }),
        }
    }

    /// Apply `f(chunk_index, a_chunk, b_chunk)` to matching fixed chunks of two slices:
    /// `chunk` elements of `a` with the `chunk · b.len() / a.len()` elements of `b` beside them.
    pub fn for_chunks2<A: Send, B: Send>(
        &self,
        a: &mut [A],
        b: &mut [B],
        chunk: usize,
        f: impl Fn(usize, &mut [A], &mut [B]) + Sync,
    ) {
        if a.is_empty() {
            return;
        }
        let cb = chunk * b.len() / a.len();
        match &self.pool {
            None => a
                .chunks_mut(chunk)
                .zip(b.chunks_mut(cb.max(1)))
                .enumerate()
                .for_each(|(c, (x, y))| f(c, x, y)),
            Some(p) => p.install(|| {
                a.par_chunks_mut(chunk)
                    .zip(b.par_chunks_mut(cb.max(1)))
                    .enumerate()
                    .for_each(|(c, (x, y))| f(c, x, y))
            }),
        }
    }
}
