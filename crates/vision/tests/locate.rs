//! Whole localization (`vision::locate::locate`) on rendered scenes, checked against the renderer's ground
//! truth: the returned matches and `M`, the rejection of wrong models, typed failures, the overlay.
//! The 50-scene rate table is the `locate_rate` example (docs/localization.md).

mod support;

use geometry::Point2;
use geometry::polyhedron::{BUILTIN_NAMES, Polyhedron};
use support::locate_scene::{Case, case};
use support::scene;
use vision::locate::{LocateError, LocateParams, RefusedBy, locate, overlay};
use vision::matching::{GradientCheck, gradient_support};
use vision::segments::{GrayView, SegmentDetector, SegmentParams};
use vision::wireframe::project_wireframe;

fn view(c: &Case) -> GrayView<'_> {
    GrayView::new(scene::W, scene::H, &c.scene.pixels).unwrap()
}

#[test]
fn every_builtin_is_found_with_true_matches_and_an_accurate_m() {
    for name in BUILTIN_NAMES {
        for seed in 0..4 {
            let c = case(name, seed);
            let l = locate(&view(&c), &c.model, &c.k_guess, &c.guess, &LocateParams::default())
                .unwrap_or_else(|e| panic!("{name} scene {seed}: {e}"));
            let loc = &l.localization;
            assert!(loc.correspondences() >= 6 && loc.matches.len() >= 4, "{name} {seed}");
            for (i, p) in &loc.matches {
                let e = (c.project(&c.model.vertices()[*i]) - p).norm();
                assert!(e < 1.5, "{name} {seed}: vertex {i} matched {e:.2} px from its true image");
            }
            for lm in &loc.line_matches {
                let s = &l.segments[lm.segment];
                let (a, b) =
                    (c.project(&c.model.vertices()[lm.edge[0]]), c.project(&c.model.vertices()[lm.edge[1]]));
                let d = (b - a).normalize();
                for p in [s.p0, s.p1] {
                    let off = ((p.x - a.x) * d.y - (p.y - a.y) * d.x).abs();
                    assert!(off < 1.5, "{name} {seed}: segment {off:.2} px off edge {:?}", lm.edge);
                }
            }
            // s*: every model vertex (hidden ones too) through M against its true image.
            for v in c.model.vertices() {
                let e = (loc.project(v).unwrap() - c.project(v)).norm();
                assert!(e < 1.0, "{name} {seed}: M puts a vertex {e:.2} px off");
            }
            assert!(loc.gradient_support.unwrap() >= 0.97);
        }
    }
}

#[test]
fn a_model_is_not_found_in_the_scenes_of_other_objects() {
    for name in BUILTIN_NAMES {
        let model = Polyhedron::builtin(name).unwrap();
        for other in BUILTIN_NAMES.iter().filter(|o| **o != name) {
            for seed in 0..2 {
                let c = case(other, seed);
                let r = locate(&view(&c), &model, &c.k_guess, &c.guess, &LocateParams::default());
                assert!(r.is_err(), "{name} returned as found in a scene of {other} ({seed})");
            }
        }
    }
}

#[test]
fn an_image_without_the_object_is_a_typed_failure() {
    let c = case("box", 0);
    let blank = vec![40u8; scene::W * scene::H];
    let img = GrayView::new(scene::W, scene::H, &blank).unwrap();
    let r = locate(&img, &c.model, &c.k_guess, &c.guess, &LocateParams::default());
    assert!(
        matches!(r, Err(LocateError::NoComponent | LocateError::Matching(_) | LocateError::Refused { .. })),
        "{r:?}"
    );
}

#[test]
fn a_refused_search_names_its_nearest_hypothesis_and_the_test_that_refused_it() {
    // The object is there and the guess is near, but no hypothesis can pass: the edge evidence's
    // log-likelihood floor out of reach, the segment path off. The reason must be the junction-free search's
    // nearest hypothesis and the test that refused it, not only the junction path's.
    let c = case("box", 0);
    let mut params = LocateParams::default();
    params.matching.evidence.min_llr = 1e9;
    params.matching.min_edge_support = 2.0;
    let r = locate(&view(&c), &c.model, &c.k_guess, &c.guess, &params);
    let Err(LocateError::Refused { refused, junctions }) = &r else { panic!("{r:?}") };
    assert!(refused.tried >= 1 && refused.support > 0.5 && refused.llr > 20.0, "{refused:?}");
    assert!(
        matches!(refused.reason, RefusedBy::Evidence(vision::evidence::Refusal::Llr { least, .. }) if least == 1e9),
        "{refused:?}"
    );
    let line = r.as_ref().unwrap_err().to_string();
    assert!(!line.contains('\n'), "{line}");
    assert!(line.contains("junction-free hypotheses") && line.contains("log-likelihood ratio"), "{line}");
    assert!(line.contains(&junctions.to_string()), "{line}");
}

#[test]
fn bad_edge_line_parameters_are_a_typed_error_not_a_failed_search() {
    let c = case("box", 0);
    let mut params = LocateParams::default();
    params.matching.edge_lines =
        Some(vision::edge_lines::EdgeLineParams { min_fraction: f64::NAN, ..Default::default() });
    let r = locate(&view(&c), &c.model, &c.k_guess, &c.guess, &params);
    assert!(matches!(r, Err(LocateError::EdgeLines(_))), "{r:?}");
}

#[test]
fn gradient_support_is_full_at_the_true_pose_and_low_a_few_pixels_off() {
    let c = case("house", 1);
    let mut det = SegmentDetector::new(SegmentParams::default()).unwrap();
    det.detect(&view(&c));
    let check = GradientCheck { image: view(&c), threshold: det.last_threshold() };
    let truth = project_wireframe(&c.model, &c.k_true, &c.truth, 8.0).unwrap();
    assert!(gradient_support(&truth, &check) > 0.98);
    // Every edge moved 4 px across itself: supported only where it crosses other edges.
    let mut off = truth.clone();
    for e in &mut off.edges {
        let d = (e.p1 - e.p0).normalize();
        let n = nalgebra::Vector2::new(-d.y, d.x) * 4.0;
        e.p0 += n;
        e.p1 += n;
    }
    assert!(gradient_support(&off, &check) < 0.2, "{}", gradient_support(&off, &check));
}

#[test]
fn the_overlay_shows_the_matches_in_yellow_on_an_image_of_the_same_size() {
    let c = case("u-block", 2);
    let l = locate(&view(&c), &c.model, &c.k_guess, &c.guess, &LocateParams::default()).unwrap();
    let img = overlay(&view(&c), &l).unwrap();
    assert_eq!((img.width(), img.height()), (scene::W, scene::H));
    let (_, p): &(usize, Point2) = &l.localization.matches[0];
    assert_eq!(img.get(p.x.round() as usize, p.y.round() as usize), [255, 230, 0]);
    // Far from the object, the gray image shows at half brightness.
    let g = c.scene.pixels[0];
    let px = img.get(0, 0);
    assert!(px == [g / 2, g / 2, g / 2] || px[1] >= 200 || px[0] >= 230, "{px:?}");
}

#[test]
fn a_junction_displaced_by_two_pixels_is_never_returned_as_a_match() {
    use vision::junctions::{JunctionParams, find_junctions};
    use vision::matching::{ImagePoint, MatchParams, match_model_seeded};
    for (name, seed) in [("box", 0), ("house", 1), ("u-block", 3)] {
        let c = case(name, seed);
        let mut det = SegmentDetector::new(SegmentParams::default()).unwrap();
        let segments = det.detect(&view(&c));
        let junctions = find_junctions(&segments, &JunctionParams::default()).unwrap();
        let mut pts: Vec<ImagePoint> = junctions.iter().map(ImagePoint::from).collect();
        // Every junction within 0.5 px of a true vertex image moves 2 px, one at a time.
        let truth = project_wireframe(&c.model, &c.k_true, &c.truth, 8.0).unwrap();
        let mut moved = 0;
        for v in &truth.vertices {
            let Some(k) = pts.iter().position(|p| (p.position - v.position).norm() < 0.5) else { continue };
            let original = pts[k].position;
            pts[k].position += nalgebra::Vector2::new(1.2, -1.6);
            let check = GradientCheck { image: view(&c), threshold: det.last_threshold() };
            let r = match_model_seeded(
                &c.model,
                &c.k_guess,
                &c.guess,
                &pts,
                &pts,
                &segments,
                Some(&check),
                (scene::W as u32, scene::H as u32),
                &MatchParams::default(),
            );
            if let Ok(l) = r {
                for (i, p) in &l.matches {
                    let e = (c.project(&c.model.vertices()[*i]) - p).norm();
                    assert!(e < 1.0, "{name} {seed}: vertex {i} returned {e:.2} px from its image");
                }
            }
            pts[k].position = original;
            moved += 1;
        }
        assert!(moved >= 4, "{name} {seed}: only {moved} junctions on true vertices");
    }
}
