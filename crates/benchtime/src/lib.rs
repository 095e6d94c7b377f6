//! A criterion [`Measurement`] of the calling thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`, nanoseconds), for
//! the workspace's benchmarks: on a shared machine it excludes the time other processes hold the core, which
//! wall time counts. Used only by `benches/` (a dev-dependency; it imports no project crate).
//!
//! ```
//! use benchtime::CpuTime;
//! let c = criterion::Criterion::default().with_measurement(CpuTime);
//! # drop(c);
//! ```

use criterion::Throughput;
use criterion::measurement::{Measurement, ValueFormatter};

/// CPU time of the calling thread, nanoseconds.
#[derive(Debug, Clone, Copy, Default)]
pub struct CpuTime;

/// The calling thread's CPU time (ns since an arbitrary origin).
pub fn thread_cpu_ns() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    ts.tv_sec as f64 * 1e9 + ts.tv_nsec as f64
}

impl Measurement for CpuTime {
    type Intermediate = f64;
    type Value = f64;
    fn start(&self) -> f64 {
        thread_cpu_ns()
    }
    fn end(&self, t0: f64) -> f64 {
        thread_cpu_ns() - t0
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuFormatter
    }
}

/// Prints CPU nanoseconds as ns, µs or ms of CPU time.
struct CpuFormatter;

impl ValueFormatter for CpuFormatter {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (div, unit) = if typical < 1e3 {
            (1.0, "ns cpu")
        } else if typical < 1e6 {
            (1e3, "us cpu")
        } else {
            (1e6, "ms cpu")
        };
        values.iter_mut().for_each(|v| *v /= div);
        unit
    }
    fn scale_throughputs(&self, _typical: f64, _t: &Throughput, _values: &mut [f64]) -> &'static str {
        "ns cpu"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns cpu"
    }
}

/// The `main` of a benchmark file with two groups: the `wall` targets measured in wall time and the `cpu`
/// targets in the thread's CPU time (by default `Criterion::default().with_measurement(CpuTime)`, or the
/// given `Criterion<CpuTime>`).
///
/// ```ignore
/// fn wall(c: &mut criterion::Criterion) { /* ... */ }
/// fn cpu(c: &mut criterion::Criterion<benchtime::CpuTime>) { /* ... */ }
/// benchtime::wall_and_cpu_main!(wall, cpu);
/// ```
#[macro_export]
macro_rules! wall_and_cpu_main {
    ($wall:path, $cpu:path) => {
        $crate::wall_and_cpu_main!(
            $wall,
            $cpu,
            criterion::Criterion::default().with_measurement($crate::CpuTime)
        );
    };
    ($wall:path, $cpu:path, $config:expr) => {
        criterion::criterion_group!(wall_clock, $wall);
        criterion::criterion_group! {
            name = cpu_clock;
            config = $config;
            targets = $cpu
        }
        criterion::criterion_main!(wall_clock, cpu_clock);
    };
}

/// The `main` of a benchmark file written once over the measurement, `fn bench<M: Measurement + 'static>(c:
/// &mut Criterion<M>, prefix: &str)`: its groups in wall time with the prefix `""`, and again in the thread's CPU
/// time with the prefix `"cpu/"`.
///
/// ```ignore
/// fn bench<M: criterion::measurement::Measurement + 'static>(c: &mut criterion::Criterion<M>, prefix: &str) {
///     c.bench_function(&format!("{prefix}sum"), |b| b.iter(|| (0..100u64).sum::<u64>()));
/// }
/// benchtime::prefixed_main!(bench);
/// ```
#[macro_export]
macro_rules! prefixed_main {
    ($bench:ident) => {
        fn bench_wall(c: &mut criterion::Criterion) {
            $bench(c, "");
        }
        fn bench_cpu(c: &mut criterion::Criterion<$crate::CpuTime>) {
            $bench(c, "cpu/");
        }
        $crate::wall_and_cpu_main!(bench_wall, bench_cpu);
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_time_grows_with_work_and_not_with_sleep() {
        let m = CpuTime;
        let t0 = m.start();
        let mut x = 0u64;
        for i in 0..5_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(i));
        }
        let busy = m.end(t0);
        let t1 = m.start();
        std::thread::sleep(std::time::Duration::from_millis(50));
        let idle = m.end(t1);
        assert!(busy > 0.0 && x != 1);
        assert!(idle < 20e6, "a 50 ms sleep counted {idle} ns of CPU");
    }
}
