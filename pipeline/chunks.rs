//! A session's chunks, processed in parallel and consumed in order.
//!
//! Every per-session table is cut into the same chunks (runs of whole tracker cycles:
//! `formats::records::CHUNK_RECORDS`), one row group each, so that a stage maps a
//! session chunk by chunk: [`map_ordered`] computes chunks on the run's threads, a window
//! at a time, and hands each result, in chunk order, to a consumer on the calling thread —
//! which appends row groups to files and folds what must be summed in order. The consumer
//! of one window runs while the next window is computed. Results are the same whatever the
//! number of threads: each chunk is computed alone, and everything order-dependent happens
//! in the consumer, in order. Memory is bounded by two windows.

use rayon::prelude::*;

/// Chunks computed at once per thread.
const PER_THREAD: usize = 2;

/// Computes `compute(j)` for every chunk `j < n` in parallel and hands the results to
/// `consume` in order; the first error stops the work and is returned.
pub fn map_ordered<T: Send, E: Send>(
    n: usize,
    compute: impl Fn(usize) -> Result<T, E> + Sync,
    mut consume: impl FnMut(usize, T) -> Result<(), E> + Send,
) -> Result<(), E> {
    let window = (PER_THREAD * rayon::current_num_threads()).max(1);
    let run = |start: usize| -> Vec<Result<T, E>> {
        let end = (start + window).min(n);
        (start..end).into_par_iter().map(&compute).collect()
    };
    let mut start = 0;
    let mut ready = run(0);
    while start < n {
        let next = start + window;
        let (done, following) = rayon::join(
            || -> Result<(), E> {
                for (j, r) in (start..).zip(ready) {
                    consume(j, r?)?;
                }
                Ok(())
            },
            || if next < n { run(next) } else { Vec::new() },
        );
        done?;
        ready = following;
        start = next;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_arrive_in_order_whatever_the_threads() {
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut seen = Vec::new();
            pool.install(|| {
                map_ordered(
                    23,
                    |j| Ok::<_, ()>(j * j),
                    |j, v| {
                        assert_eq!(v, j * j);
                        seen.push(j);
                        Ok(())
                    },
                )
            })
            .unwrap();
            assert_eq!(seen, (0..23).collect::<Vec<_>>());
        }
    }

    #[test]
    fn the_first_error_in_order_is_returned() {
        let mut seen = Vec::new();
        let r = map_ordered(
            10,
            |j| if j == 6 || j == 8 { Err(j) } else { Ok(j) },
            |j, _| {
                seen.push(j);
                Ok(())
            },
        );
        assert_eq!(r, Err(6));
        assert_eq!(seen, (0..6).collect::<Vec<_>>());
    }
}
