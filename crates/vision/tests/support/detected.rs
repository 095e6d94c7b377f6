//! The junction and network tests' scenes: a box, a wedge and an L-block, each rendered from 8 seeds with
//! σ = 3 noise and clutter, with the segments and junctions the library finds in them at its defaults.
//! Needs `mod scene;` (tests/support/scene.rs) declared next to it.
#![allow(dead_code)]

use super::scene::{self, Scene, SceneOptions, Solid};
use vision::junctions::{Junction, JunctionParams, find_junctions};
use vision::segments::{GrayView, Segment, SegmentDetector, SegmentParams};

/// One rendered scene and what was detected in it: the solid's index in [`three_solids`], the seed within
/// its 8 (0–7), the scene with its truth, the segments and their junctions.
pub type Detected = (usize, u64, Scene, Vec<Segment>, Vec<Junction>);

/// The box, the wedge and the L-block of the tests.
pub fn three_solids() -> [Solid; 3] {
    [
        scene::cuboid(0.15, 0.12, 0.09),
        scene::wedge(0.16, 0.12, 0.10),
        scene::l_block(0.16, 0.07, 0.10, 0.06, 0.09),
    ]
}

/// The 24 scenes: solid `k` rendered with render seed `seed_base + 100 k + seed` for seeds 0–7, σ = 3 and
/// `clutter` background shapes.
pub fn detected_scenes(seed_base: u64, clutter: usize) -> Vec<Detected> {
    let mut det = SegmentDetector::new(SegmentParams::default()).unwrap();
    let mut out = Vec::new();
    for (k, solid) in three_solids().iter().enumerate() {
        for seed in 0..8u64 {
            let sc = scene::render(
                solid,
                seed_base + 100 * k as u64 + seed,
                SceneOptions { noise_sigma: 3.0, clutter },
            );
            let segments = det.detect(&GrayView::new(scene::W, scene::H, &sc.pixels).unwrap());
            let junctions = find_junctions(&segments, &JunctionParams::default()).unwrap();
            out.push((k, seed, sc, segments, junctions));
        }
    }
    out
}
