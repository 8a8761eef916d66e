//! Interleaved, paired timing of a fast implementation and its reference, for the benchmark
//! gate (`cargo xtask bench-gate`).
//!
//! Not a benchmark framework and not a statistics library: criterion times each bench on its
//! own, minutes apart from its reference, so anything that slows the machine for a while (a
//! neighbour on the host, a frequency change) lands on one side of a ratio only. This crate
//! times the two sides of a [`Pair`] in alternation, in one process, round after round, so
//! that both see the same machine; the ratio of each round is what the gate reads.
//! The statistics (the median ratio and its confidence bound) are `xtask`'s.
//!
//! Entry point: a `harness = false` bench target builds its pairs and calls [`main`], which
//! reads the gate's flags (`--out-dir DIR`, `--budget-ms MS`, `--slowdown K`, `--filter TEXT`)
//! and writes one [`Record`] per pair as JSON, into `DIR/<crate>.json`.
//!
//! Invariants: a sample is timed on the calling thread's CPU clock where the OS has one
//! ([`now`]; Linux), so time the thread spent preempted is not counted; both sides of a pair
//! run on the calling thread, in an order that alternates between rounds (fast first in even
//! rounds, the reference first in odd ones).

#![warn(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use serde::{Deserialize, Serialize};

/// Runs `n` iterations of one side and returns the time they took on [`now`]'s clock (what
/// the caller times may exclude set-up between iterations, as criterion's `iter_custom`).
pub type Timed<'a> = Box<dyn FnMut(u64) -> Duration + 'a>;

/// A fast implementation and the reference it is gated against.
pub struct Pair<'a> {
    /// The fast side's bench id, as in `bench-floors.json` (`train/a2c_lstm_update`).
    pub fast: String,
    /// The reference's bench id (`stock/a2c_lstm_update`).
    pub slow: String,
    fast_fn: Timed<'a>,
    slow_fn: Timed<'a>,
}

impl std::fmt::Debug for Pair<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pair").field("fast", &self.fast).field("slow", &self.slow).finish_non_exhaustive()
    }
}

impl<'a> Pair<'a> {
    /// A pair of sides that time their own iterations.
    pub fn timed(fast: &str, slow: &str, fast_fn: Timed<'a>, slow_fn: Timed<'a>) -> Pair<'a> {
        Pair { fast: fast.to_string(), slow: slow.to_string(), fast_fn, slow_fn }
    }

    /// A pair of sides whose every call is one iteration, timed as a whole batch.
    pub fn calls(
        fast: &str,
        slow: &str,
        mut fast_fn: impl FnMut() + 'a,
        mut slow_fn: impl FnMut() + 'a,
    ) -> Pair<'a> {
        Pair::timed(
            fast,
            slow,
            Box::new(move |n| time_calls(n, &mut fast_fn)),
            Box::new(move |n| time_calls(n, &mut slow_fn)),
        )
    }
}

/// Times `n` calls of `f` on [`now`]'s clock.
pub fn time_calls(n: u64, f: &mut impl FnMut()) -> Duration {
    let t0 = now();
    for _ in 0..n {
        f();
    }
    now().saturating_sub(t0)
}

/// The calling thread's CPU time on Linux (`CLOCK_THREAD_CPUTIME_ID`): it stops while the
/// thread is preempted, so another job on the machine costs the sample nothing but cache. On
/// other systems (and 32-bit Linux, whose `timespec` is narrower), the monotonic clock since
/// the first call.
pub fn now() -> Duration {
    #[cfg(all(target_os = "linux", target_pointer_width = "64"))]
    {
        #[repr(C)]
        struct Timespec {
            sec: i64,
            nsec: i64,
        }
        unsafe extern "C" {
            fn clock_gettime(clock: i32, tp: *mut Timespec) -> i32;
        }
        const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
        let mut t = Timespec { sec: 0, nsec: 0 };
        // SAFETY: `t` is a valid, writable timespec; the call only writes it.
        let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut t) };
        if rc == 0 {
            return Duration::new(t.sec.max(0) as u64, t.nsec.clamp(0, 999_999_999) as u32);
        }
    }
    static START: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
    START.get_or_init(std::time::Instant::now).elapsed()
}

/// What the gate asks of one measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// Time to spend on one pair's rounds (both sides together).
    pub budget: Duration,
    /// Rounds at least, whatever the budget.
    pub min_rounds: usize,
    /// Rounds at most.
    pub max_rounds: usize,
    /// How long one side's sample should last (its iteration count is chosen for it).
    pub sample: Duration,
    /// After each sample, the fast side's thread spins for this factor minus one times the
    /// sample's time (1 = as it is): a deliberate slowdown of the fast side by this factor,
    /// to show the gate catches it.
    pub slowdown: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            budget: Duration::from_millis(2500),
            min_rounds: 21,
            max_rounds: 301,
            sample: Duration::from_millis(5),
            slowdown: 1.0,
        }
    }
}

/// One pair's rounds: the time per iteration of each side in each round, in nanoseconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// The fast side's bench id.
    pub fast: String,
    /// The reference's bench id.
    pub slow: String,
    /// Iterations per sample of the fast side (before any slowdown) and of the reference.
    pub iters: [u64; 2],
    /// The slowdown applied to the fast side (1 when none).
    pub slowdown: f64,
    /// `[fast ns per iteration, reference ns per iteration]`, one entry per round.
    pub rounds: Vec<[f64; 2]>,
}

fn per_iter(d: Duration, n: u64) -> f64 {
    d.as_secs_f64() * 1e9 / n as f64
}

/// Iterations that make one sample of a side that takes `ns` per iteration last `target`.
fn iterations_for(ns: f64, target: Duration) -> u64 {
    let ns = ns.max(1.0);
    ((target.as_secs_f64() * 1e9 / ns).ceil() as u64).max(1)
}

/// Busy-waits until [`now`] has advanced by `d`, and returns how far it advanced.
fn spin_for(d: Duration) -> Duration {
    let t0 = now();
    let mut x = 0u64;
    loop {
        for _ in 0..64 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        let spent = now().saturating_sub(t0);
        if spent >= d {
            return spent;
        }
    }
}

/// Estimates a side's mean time per iteration: batches of 1, 2, 4, ... iterations until one
/// batch lasts `sample` and the side has run for `warm` in all. The mean, not the fastest
/// call, because one iteration's cost may vary (a belief update depends on the support it
/// starts from), and a sample sized from the fastest one would run for seconds.
fn mean_per_iter(side: &mut Timed<'_>, sample: Duration, warm: Duration) -> f64 {
    let (mut n, mut spent) = (1u64, Duration::ZERO);
    loop {
        let d = side(n).max(Duration::from_nanos(1));
        spent += d;
        if (d >= sample && spent >= warm) || n >= 1 << 40 {
            return per_iter(d, n);
        }
        if d < sample {
            n = n.saturating_mul(2);
        }
    }
}

/// Measures one pair: a warm-up of each side, then rounds that time both, alternating which
/// goes first, until the budget is spent (counted on [`now`]'s clock, at least `min_rounds`
/// and at most `max_rounds` rounds).
pub fn measure(pair: &mut Pair<'_>, opts: &Options) -> Record {
    let warm = opts.budget / 10;
    let t_fast = mean_per_iter(&mut pair.fast_fn, opts.sample, warm);
    let t_slow = mean_per_iter(&mut pair.slow_fn, opts.sample, warm);
    let n_fast = iterations_for(t_fast, opts.sample);
    let n_slow = iterations_for(t_slow, opts.sample);
    // A slowdown costs real time on the same clock, whatever the iteration count: after each
    // sample of the fast side, the thread spins for (slowdown - 1) times what the sample took.
    let slowed = |d: Duration| {
        if opts.slowdown > 1.0 { d + spin_for(d.mul_f64(opts.slowdown - 1.0)) } else { d }
    };
    let mut out = Vec::with_capacity(opts.max_rounds);
    let mut spent = Duration::ZERO;
    let mut r = 0;
    while r < opts.max_rounds && (r < opts.min_rounds || spent < opts.budget) {
        let (f, s) = if r % 2 == 0 {
            let f = slowed((pair.fast_fn)(n_fast));
            (f, (pair.slow_fn)(n_slow))
        } else {
            let s = (pair.slow_fn)(n_slow);
            (slowed((pair.fast_fn)(n_fast)), s)
        };
        spent += f + s;
        out.push([per_iter(f, n_fast), per_iter(s, n_slow)]);
        r += 1;
    }
    Record {
        fast: pair.fast.clone(),
        slow: pair.slow.clone(),
        iters: [n_fast, n_slow],
        slowdown: opts.slowdown,
        rounds: out,
    }
}

/// The flags a gate bench takes (cargo adds `--bench`, which is ignored).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Args {
    /// The directory to write the records into (`<crate>.json`, a JSON array); standard
    /// output when absent.
    pub out_dir: Option<std::path::PathBuf>,
    /// Only the pairs whose fast id contains this text.
    pub filter: Option<String>,
    /// The measurement options.
    pub options: Options,
}

/// A flag the gate bench does not understand, or a value it cannot read.
#[derive(Debug, PartialEq)]
pub struct ArgError(pub String);

impl std::fmt::Display for ArgError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ArgError {}

impl Args {
    /// Parses the flags after the program name.
    pub fn parse(args: impl IntoIterator<Item = String>) -> Result<Args, ArgError> {
        let mut out = Args::default();
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            let mut value = |name: &str| it.next().ok_or_else(|| ArgError(format!("{name} needs a value")));
            match a.as_str() {
                "--bench" => {}
                "--out-dir" => out.out_dir = Some(value("--out-dir")?.into()),
                "--filter" => out.filter = Some(value("--filter")?),
                "--budget-ms" => {
                    let v = value("--budget-ms")?;
                    let ms: u64 =
                        v.parse().map_err(|_| ArgError(format!("--budget-ms {v}: not a whole number")))?;
                    out.options.budget = Duration::from_millis(ms);
                }
                "--slowdown" => {
                    let v = value("--slowdown")?;
                    let k: f64 = v.parse().map_err(|_| ArgError(format!("--slowdown {v}: not a number")))?;
                    if !(1.0..=10.0).contains(&k) {
                        return Err(ArgError(format!("--slowdown {v}: must lie in [1, 10]")));
                    }
                    out.options.slowdown = k;
                }
                other => return Err(ArgError(format!("unknown flag {other:?}"))),
            }
        }
        Ok(out)
    }
}

/// A gate bench's `main`: measures every selected pair in turn and writes their records.
///
/// Progress goes to standard error, one line a pair. A bad flag or an unwritable output ends
/// the process with status 2.
pub fn main(crate_name: &str, mut pairs: Vec<Pair<'_>>) {
    let args = match Args::parse(std::env::args().skip(1)) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{crate_name} gate: {e}");
            std::process::exit(2);
        }
    };
    let mut records = Vec::new();
    for pair in &mut pairs {
        if args.filter.as_ref().is_some_and(|f| !pair.fast.contains(f.as_str())) {
            continue;
        }
        let r = measure(pair, &args.options);
        let mut ratios: Vec<f64> = r.rounds.iter().map(|[f, s]| s / f).collect();
        ratios.sort_by(f64::total_cmp);
        eprintln!(
            "{crate_name} gate: {} against {}: {} rounds, median ratio {:.2}",
            r.fast,
            r.slow,
            r.rounds.len(),
            ratios[ratios.len() / 2]
        );
        records.push(r);
    }
    let text = match serde_json::to_string(&records) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{crate_name} gate: {e}");
            std::process::exit(2);
        }
    };
    match &args.out_dir {
        Some(dir) => {
            let p = dir.join(format!("{crate_name}.json"));
            if let Err(e) = std::fs::write(&p, text + "\n") {
                eprintln!("{crate_name} gate: writing {}: {e}", p.display());
                std::process::exit(2);
            }
        }
        None => println!("{text}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_parse_and_refuse_nonsense() {
        let a = Args::parse(
            ["--bench", "--out-dir", "x", "--budget-ms", "300", "--slowdown", "1.3", "--filter", "b16"]
                .map(String::from),
        )
        .unwrap();
        assert_eq!(a.out_dir.as_deref(), Some(std::path::Path::new("x")));
        assert_eq!(a.options.budget, Duration::from_millis(300));
        assert_eq!(a.options.slowdown, 1.3);
        assert_eq!(a.filter.as_deref(), Some("b16"));
        assert!(Args::parse(["--slowdown", "0.5"].map(String::from)).is_err());
        assert!(Args::parse(["--budget-ms", "x"].map(String::from)).is_err());
        assert!(Args::parse(["--out-dir"].map(String::from)).is_err());
        assert!(Args::parse(["--frobnicate"].map(String::from)).is_err());
    }

    /// Two sides with a known cost in counted units (not time): the record's iteration
    /// counts and alternation are checked through how often each side ran; the slowdown is
    /// real time spun on the clock after each fast sample.
    #[test]
    fn rounds_alternate_and_the_slowdown_adds_its_share_of_the_fast_sides_time() {
        use std::cell::RefCell;
        let log = RefCell::new(Vec::new());
        let unit = Duration::from_micros(10);
        let mut pair = Pair::timed(
            "fast",
            "slow",
            Box::new(|n| {
                log.borrow_mut().push(('f', n));
                unit * n as u32
            }),
            Box::new(|n| {
                log.borrow_mut().push(('s', n));
                unit * 4 * n as u32
            }),
        );
        let opts = Options { slowdown: 1.5, min_rounds: 4, max_rounds: 4, ..Options::default() };
        let r = measure(&mut pair, &opts);
        assert_eq!(r.rounds.len(), 4);
        // 5 ms samples: 500 iterations of 10 µs, 125 of 40 µs.
        assert_eq!(r.iters, [500, 125]);
        for [f, s] in &r.rounds {
            // 500 iterations of 10 µs, then half their 5 ms spun: 1.5 times the cost (the
            // spin may overshoot by a scheduler tick at most).
            assert!((15_000.0..15_000.0 * 1.2).contains(f), "{f}");
            assert!((s - 40_000.0).abs() < 1e-6, "{s}");
        }
        let log = log.borrow();
        // The warm-up's batches come first; the last eight calls are the four rounds.
        let rounds = &log[log.len() - 8..];
        let order: Vec<char> = rounds.iter().map(|(c, _)| *c).collect();
        assert_eq!(order, ['f', 's', 's', 'f', 'f', 's', 's', 'f']);
        assert!(rounds.iter().all(|&(c, n)| n == if c == 'f' { 500 } else { 125 }));
    }

    /// A side whose iterations alternate between 1 µs and 99 µs (a belief update is cheap or
    /// dear by its support): the sample is sized from the mean, 50 µs, so a round stays near
    /// 5 ms instead of the 0.5 s that sizing from the cheapest call would give.
    #[test]
    fn a_side_of_uneven_cost_is_sized_from_its_mean() {
        let mut k = 0u64;
        let uneven = move |n: u64| {
            let mut d = Duration::ZERO;
            for _ in 0..n {
                d += Duration::from_micros(if k.is_multiple_of(2) { 1 } else { 99 });
                k += 1;
            }
            d
        };
        let mut pair = Pair::timed("fast", "slow", Box::new(uneven), Box::new(Duration::from_micros));
        let opts = Options { min_rounds: 3, max_rounds: 50, ..Options::default() };
        let r = measure(&mut pair, &opts);
        assert!((90..=110).contains(&r.iters[0]), "{:?}", r.iters);
        assert_eq!(r.iters[1], 5000);
        // The budget of 2.5 s in rounds of about 10 ms is more than 50: the cap holds.
        assert_eq!(r.rounds.len(), 50);
    }

    #[test]
    fn the_clock_moves_forward_with_work() {
        let t0 = now();
        let mut x = 0u64;
        for i in 0..2_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(i));
        }
        assert!(now() > t0, "{x}");
    }
}
