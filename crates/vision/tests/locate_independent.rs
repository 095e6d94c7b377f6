//! `locate` on the committed scenes of the independent generator (`bench/imagegen/scenes.py`,
//! `tests/data/locate/`): never a wrong success, at least a floor of localized scenes per set, and the generator's truth agrees with our camera model
//! (its lens distortion is OpenCV's `projectPoints`, an independent implementation of the same model).
//! The rates on larger generated sets are the `locate_independent` example's (docs/localization.md).

mod support;

use support::independent::{Verdict, fixtures, judge, load_dir, truth_is_consistent};
use vision::locate::{LocateParams, locate};
use vision::segments::GrayView;

fn run_set(set: &str) -> (usize, usize) {
    let scenes = load_dir(&fixtures().join(set));
    assert!(!scenes.is_empty(), "{set}: no scenes");
    let mut localized = 0;
    for s in &scenes {
        assert!(truth_is_consistent(s), "{}: truth and camera model disagree", s.name);
        let view = GrayView::new(s.image.width(), s.image.height(), s.image.data()).unwrap();
        let r = locate(&view, &s.model, &s.k_guess, &s.guess, &LocateParams::default());
        match judge(s, &r) {
            Verdict::Wrong(why) => panic!("{set}/{}: wrong success: {why}", s.name),
            Verdict::Localized { .. } => localized += 1,
            Verdict::Failed(_) => {}
        }
    }
    (localized, scenes.len())
}

/// Localized fixtures of the default method, as measured on the fixtures drawn with exactly point-sampled
/// faces (docs/localization.md, "Failure breakdown of the independent sets": 8 of the 18 `dev` scenes, 0 of
/// the 5 `dev-focal25` ones, 1 of the 5 `heldout` ones): the test guards against wrong successes on every
/// set, the rates are the example's.
const FLOORS: [(&str, usize); 3] = [("dev", 8), ("dev-focal25", 0), ("heldout", 1)];

#[test]
fn independent_scenes_give_no_wrong_success_and_localize_at_least_the_floor() {
    for (set, floor) in FLOORS {
        let (ok, n) = run_set(set);
        eprintln!("{set}: {ok} of {n} localized (floor {floor})");
        assert!(ok >= floor, "{set}: {ok} of {n} localized, below the floor of {floor}");
    }
}

/// Fixtures where one of the guess search's refined hypotheses puts every visible vertex within 3 px of its
/// true image, before any verification (docs/localization.md, "Failure breakdown of the independent sets":
/// 16 of 18, 1 of 5, 5 of 5 on the fixtures drawn with exactly point-sampled faces).
const RECALL_FLOORS: [(&str, usize); 3] = [("dev", 16), ("dev-focal25", 1), ("heldout", 5)];

#[test]
fn the_guess_search_has_a_hypothesis_near_the_truth_in_at_least_the_floor_of_scenes() {
    use vision::camfit::PinholeView;
    use vision::guess_search::{GuessSearch, search};
    for (set, floor) in RECALL_FLOORS {
        let scenes = load_dir(&fixtures().join(set));
        let mut near = 0;
        for s in scenes.iter().filter(|s| !s.k_guess.is_distorted()) {
            let view = GrayView::new(s.image.width(), s.image.height(), s.image.data()).unwrap();
            let mut det = vision::segments::SegmentDetector::new(Default::default()).unwrap();
            det.detect(&view);
            let guess = PinholeView { intrinsics: s.k_guess, camera_T_object: s.guess };
            let cams = search(&s.model, &guess, &view, det.last_threshold(), &GuessSearch::default());
            let err = |c: &PinholeView| {
                (0..s.model.vertices().len())
                    .filter(|&i| s.visible[i])
                    .map(|i| {
                        c.project(&s.model.vertices()[i]).map_or(f64::INFINITY, |p| (p - s.seen_px[i]).norm())
                    })
                    .fold(0.0, f64::max)
            };
            near += usize::from(cams.iter().any(|c| err(c) <= 3.0));
        }
        eprintln!("{set}: a hypothesis within 3 px in {near} of {} (floor {floor})", scenes.len());
        assert!(
            near >= floor,
            "{set}: a hypothesis within 3 px in {near} scenes, below the floor of {floor}"
        );
    }
}
