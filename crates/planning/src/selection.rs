//! Ranking: the caller's filters (reachability predicate, mark visibility, arm) applied lazily to the
//! candidates in order of their secondary criteria, the best of each face pair first; then the
//! Ferrari–Canny ε of the chosen ones (shared between samples of identical patches) and the score.

use crate::grasp::{Candidate, Grasp};
use crate::quality;
use crate::reach::Unreachable;
use crate::reject::{Reject, Rejections};
use crate::sampling::Setting;
use crate::visibility::marks_visible;
use std::collections::BTreeSet;

/// The caller's filters on one candidate; the arm's joint solutions are stored in the grasp.
fn passes_filters(s: &Setting, g: &mut Grasp) -> Result<(), Reject> {
    let o = s.options;
    if let Some(reach) = o.reachable
        && !reach(&g.object_T_gripper)
    {
        return Err(Reject::Unreachable);
    }
    if let Some(cam) = &o.camera {
        let pre = g.pre_grasp(o.standoff);
        if !marks_visible(s.gripper, &g.object_T_gripper, cam, s.collider)
            || !marks_visible(s.gripper, &pre, cam, s.collider)
        {
            return Err(Reject::MarksNotVisible);
        }
    }
    if let Some(arm) = &o.arm {
        g.joints = Some(arm.solve(&g.object_T_gripper, o.standoff).map_err(|e| match e {
            Unreachable::NearSingular => Reject::NearSingular,
            Unreachable::JointBelowTable => Reject::ArmBelowTable,
            Unreachable::OutOfReach | Unreachable::NoSolution => Reject::Unreachable,
        })?);
    }
    Ok(())
}

/// Sorts the candidates by their secondary criteria and picks up to `wanted` passing the caller's filters:
/// pass 1 the best of each region pair, pass 2 the best of the rest. Returns them and the number of
/// candidates left unexamined.
pub(crate) fn select(
    s: &Setting,
    mut candidates: Vec<Candidate>,
    wanted: usize,
    rejected: &mut Rejections,
) -> (Vec<Candidate>, usize) {
    candidates.sort_by(|a, b| b.pre_score.total_cmp(&a.pre_score));
    let mut examined = vec![false; candidates.len()];
    let mut selected: Vec<Candidate> = Vec::new();
    let mut seen_pairs = BTreeSet::new();
    let pair_key = |c: &Candidate| {
        let mut key = c.regions;
        key.sort_unstable();
        key
    };
    for pass in 0..2 {
        for (i, cand) in candidates.iter_mut().enumerate() {
            if selected.len() >= wanted {
                break;
            }
            if examined[i] || (pass == 0 && seen_pairs.contains(&pair_key(cand))) {
                continue;
            }
            examined[i] = true;
            match passes_filters(s, &mut cand.grasp) {
                Ok(()) => {
                    seen_pairs.insert(pair_key(cand));
                    selected.push(cand.clone());
                }
                Err(r) => rejected.add(r),
            }
        }
    }
    (selected, examined.iter().filter(|e| !**e).count())
}

/// The patch corners of a grasp rounded to 1 nm and sorted per contact: samples with equal keys (ψ and
/// ψ + π; ψ + π/2 for square pads) have the same wrench set, hence the same ε.
fn patch_key(g: &Grasp) -> Vec<i64> {
    let mut key: Vec<i64> = Vec::with_capacity(24);
    for c in &g.contacts {
        let mut corners: Vec<[i64; 3]> =
            c.patch.iter().map(|p| [p.x, p.y, p.z].map(|v| (v * 1e9).round() as i64)).collect();
        corners.sort_unstable();
        key.extend(corners.iter().flatten());
    }
    key
}

/// ε and the score of the selected candidates (ε = 0 rejected as no force closure), best score first, at
/// most `max_grasps`; and the number of hulls computed.
pub(crate) fn score(
    s: &Setting,
    selected: Vec<Candidate>,
    rejected: &mut Rejections,
) -> (Vec<Candidate>, usize) {
    let o = s.options;
    let mut cache: Vec<(Vec<i64>, f64)> = Vec::new();
    let mut out = Vec::new();
    for mut cand in selected {
        let key = patch_key(&cand.grasp);
        cand.grasp.epsilon = match cache.iter().find(|(k, _)| *k == key) {
            Some(&(_, e)) => e,
            None => {
                let e = quality::epsilon(&cand.grasp.contacts, o.friction, o.pyramid_edges, &s.com, s.lambda);
                cache.push((key, e));
                e
            }
        };
        if cand.grasp.epsilon <= 0.0 {
            rejected.add(Reject::NoForceClosure);
            continue;
        }
        cand.grasp.score = o.weights.epsilon * cand.grasp.epsilon + cand.pre_score;
        out.push(cand);
    }
    out.sort_by(|a, b| b.grasp.score.total_cmp(&a.grasp.score));
    out.truncate(o.max_grasps);
    (out, cache.len())
}
