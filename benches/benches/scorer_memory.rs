//! The LPNN method's memory against the number of candidates (issue: "memory linear in the
//! candidates"): for each cloud size, the peak resident memory that scoring and the spread
//! selection add to the process, measured by resetting Linux's peak counter
//! (`/proc/self/clear_refs`) before each run and reading `VmHWM` after it. Prints a table and
//! bytes per candidate; not a timing (criterion measures the time in `scorer`). A second table
//! does the same for the polish (`lpnn bake`'s default) at R_t 0.9, up to 100,000 candidates
//! (16 s each there).

use glam::UVec3;
use lpnn_core::placement::{PlacementMethod, Target};
use lpnn_core::select::SelectRule;
use lpnn_score::Lpnn;

fn status_kb(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let lpnn = Lpnn::builtin(SelectRule::Spread, rayon::current_num_threads())
        .unwrap()
        .with_polish(false);
    let polished = Lpnn::builtin(SelectRule::Spread, rayon::current_num_threads())
        .unwrap()
        .with_polish(true);
    // Warm the runtime up once, so its own allocations are not counted against the first size.
    let mut rows = Vec::new();
    let mut polished_rows = Vec::new();
    for n in [1_000usize, 10_000, 50_000, 100_000, 200_000, 400_000] {
        let side = (n as f64).cbrt().ceil() as u32;
        let lattice = lpnn_benches::Lattice::new(UVec3::splat(side), n, 0.5);
        // Lit-room-like features: six shadings, variances, occlusion, varying smoothly.
        let features: Vec<[f32; 30]> = (0..n)
            .map(|i| {
                let x = (i as f32 * 0.001).sin().abs() + 0.1;
                std::array::from_fn(|k| match k {
                    3 | 7 | 11 | 15 | 19 | 23 => 1.0,
                    24..=30 => x * 0.01,
                    _ => x * (1.0 + k as f32 * 0.05),
                })
            })
            .collect();
        let sh = vec![lpnn_core::sh::Sh9Rgb::ZERO; n];
        let input = lattice.input(&sh, &features);
        if n == 1_000 {
            lpnn.place(&input, Target::Count(n / 2)).unwrap();
        }
        let peak_of = |m: &Lpnn, keep: usize| {
            let reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
            let before = status_kb("VmRSS:").unwrap_or(0);
            let kept = m.place(&input, Target::Count(keep)).unwrap().kept.len();
            let peak = status_kb("VmHWM:").unwrap_or(0);
            if !reset {
                eprintln!(
                    "cannot reset the peak counter: sizes below the largest so far read high"
                );
            }
            (n, kept, peak.saturating_sub(before))
        };
        rows.push(peak_of(&lpnn, n / 2));
        if n <= 100_000 {
            polished_rows.push(peak_of(&polished, n / 10));
        }
    }
    for (title, rows) in [
        ("scores and spread selection, R_t 0.5", &rows),
        ("with the polish, R_t 0.9", &polished_rows),
    ] {
        println!("\n{title}\n");
        println!("| candidates | kept | peak memory added | per candidate |");
        println!("|---|---|---|---|");
        for (n, kept, kb) in rows {
            println!(
                "| {n} | {kept} | {:.1} MB | {:.0} bytes |",
                *kb as f64 / 1024.0,
                *kb as f64 * 1024.0 / *n as f64
            );
        }
    }
}
