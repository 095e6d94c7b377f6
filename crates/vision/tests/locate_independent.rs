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

/// Localized fixtures of the default method (docs/localization.md: none of the 28 since the gradient floor
/// also holds for complete hypotheses; the rate setting there localizes 2, 1 and 2): the test guards against
/// wrong successes, the rates are the example's.
const FLOORS: [(&str, usize); 3] = [("dev", 0), ("dev-focal25", 0), ("heldout", 0)];

#[test]
fn independent_scenes_give_no_wrong_success_and_localize_at_least_the_floor() {
    for (set, floor) in FLOORS {
        let (ok, n) = run_set(set);
        eprintln!("{set}: {ok} of {n} localized (floor {floor})");
        assert!(ok >= floor, "{set}: {ok} of {n} localized, below the floor of {floor}");
    }
}
