//! Segment quality and speed on rendered polyhedra (box and wedge, random poses), against the true projected
//! edges: the figures of `docs/localization.md`.
//!
//! `cargo run --release -p servograsp-vision --example segment_quality [-- FRAMES]`; add
//! `--features compare-lsdetect` (and `RAYON_NUM_THREADS=1`) for the `lsdetect` crate side by side.

#[path = "../tests/support/scene.rs"]
mod scene;

use std::time::Instant;
use vision::segments::{GrayView, SegmentDetector, SegmentParams};

type Detector = Box<dyn FnMut(&[u8]) -> Vec<[f64; 4]>>;

fn detectors() -> Vec<(&'static str, Detector)> {
    let mut det = SegmentDetector::new(SegmentParams::default()).expect("default parameters");
    let mut out = Vec::new();
    #[allow(unused_mut)]
    let mut v: Vec<(&'static str, Detector)> = vec![(
        "servograsp",
        Box::new(move |px: &[u8]| {
            let view = GrayView::new(scene::W, scene::H, px).expect("image");
            det.detect_into(&view, &mut out);
            out.iter().map(|s| [s.p0.x, s.p0.y, s.p1.x, s.p1.y]).collect()
        }),
    )];
    #[cfg(feature = "compare-lsdetect")]
    v.push((
        "lsdetect 0.4 (scale 0.8)",
        Box::new(|px: &[u8]| {
            lsdetect::detect(px, scene::W, scene::H, lsdetect::SCALE)
                .expect("image")
                .iter()
                .map(|s| [s.x1, s.y1, s.x2, s.y2])
                .collect()
        }),
    ));
    #[cfg(feature = "compare-lsdetect")]
    v.push((
        "lsdetect 0.4 (scale 1)",
        Box::new(|px: &[u8]| {
            lsdetect::detect(px, scene::W, scene::H, 1.0)
                .expect("image")
                .iter()
                .map(|s| [s.x1, s.y1, s.x2, s.y2])
                .collect()
        }),
    ));
    v
}

/// CPU time of this process, seconds (all threads), so that the figures hold on a loaded machine.
fn process_cpu_seconds() -> Option<f64> {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    (rc == 0).then_some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    table(std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(30));
}

/// The table over `frames` frames per row.
fn table(frames: u64) {
    let solids = [
        scene::cuboid(0.15, 0.12, 0.09),
        scene::wedge(0.16, 0.12, 0.10),
        scene::l_block(0.16, 0.07, 0.10, 0.06, 0.09),
    ];
    println!(
        "| sigma | clutter | detector | ms wall (median) | ms CPU (median) | segments/img | matched/img | dist median px | dist p90 px | \
         edges found | fragments/edge | unmatched/img |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let names = ["box", "wedge", "L-block"];
    let mut per_solid = Vec::new();
    for &(sigma, clutter) in &[(0.0, 0usize), (3.0, 0), (3.0, 12), (10.0, 12)] {
        let opts = scene::SceneOptions { noise_sigma: sigma, clutter };
        let scenes: Vec<scene::Scene> = solids
            .iter()
            .enumerate()
            .flat_map(|(k, s)| (0..frames).map(move |i| scene::render(s, 1000 * k as u64 + i, opts)))
            .collect();
        if (sigma, clutter) == (3.0, 12) {
            let mut det = SegmentDetector::new(SegmentParams::default()).expect("default parameters");
            for (k, name) in names.iter().enumerate() {
                let mut stats = scene::MatchStats::default();
                for sc in &scenes[k * frames as usize..(k + 1) * frames as usize] {
                    let view = GrayView::new(scene::W, scene::H, &sc.pixels).expect("image");
                    let segs: Vec<[f64; 4]> =
                        det.detect(&view).iter().map(|s| [s.p0.x, s.p0.y, s.p1.x, s.p1.y]).collect();
                    scene::match_segments(&segs, &sc.edges, &mut stats);
                }
                per_solid.push((name, scene::median(&stats.dists), scene::percentile(&stats.dists, 90.0)));
            }
        }
        for (name, mut det) in detectors() {
            let mut stats = scene::MatchStats::default();
            let (mut times, mut cpu) = (Vec::new(), Vec::new());
            for sc in &scenes {
                let _ = det(&sc.pixels);
                let c0 = process_cpu_seconds();
                let t0 = Instant::now();
                let segs = det(&sc.pixels);
                times.push(t0.elapsed().as_secs_f64() * 1e3);
                if let (Some(a), Some(b)) = (c0, process_cpu_seconds()) {
                    cpu.push((b - a) * 1e3);
                }
                scene::match_segments(&segs, &sc.edges, &mut stats);
            }
            let n = scenes.len() as f64;
            let found =
                stats.coverage.iter().filter(|&&c| c > 0.5).count() as f64 / stats.coverage.len() as f64;
            println!(
                "| {sigma} | {clutter} | {name} | {:.2} | {:.2} | {:.1} | {:.1} | {:.3} | {:.3} | {:.1}% | {:.2} | {:.2} |",
                scene::median(&times),
                scene::median(&cpu),
                stats.segments as f64 / n,
                stats.matched as f64 / n,
                scene::median(&stats.dists),
                scene::percentile(&stats.dists, 90.0),
                100.0 * found,
                stats.fragments as f64 / stats.coverage.len() as f64,
                (stats.segments - stats.matched) as f64 / n,
            );
        }
    }
    println!();
    println!("| solid (servograsp, sigma 3, clutter 12) | dist median px | dist p90 px |");
    println!("|---|---|---|");
    for (name, med, p90) in per_solid {
        println!("| {name} | {med:.3} | {p90:.3} |");
    }
}

#[cfg(test)]
mod tests {
    /// The harness runs end to end (one frame per row; the figures come from `cargo run --release`).
    #[test]
    fn the_table_runs() {
        super::table(1);
    }
}
