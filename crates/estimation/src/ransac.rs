//! A generic, seeded RANSAC loop with MSAC scoring, adaptive termination and local optimisation
//! (LO-RANSAC: each new best model is refitted on its inliers with a non-minimal solver).
//!
//! An estimator implements [`RansacProblem`] (a minimal solver, a residual, optionally a non-minimal fit)
//! and calls [`ransac`]. Results depend only on the seed, never on timing or threads.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The largest minimal sample size [`ransac`] supports.
pub const MAX_SAMPLE: usize = 16;

/// A robust-estimation problem: data indexed `0..num_data()`, a model fitted from `sample_size()` of them.
pub trait RansacProblem {
    /// The model being estimated.
    type Model: Clone;
    /// Number of data points.
    fn num_data(&self) -> usize;
    /// Size of a minimal sample (at most [`MAX_SAMPLE`]).
    fn sample_size(&self) -> usize;
    /// The model of a minimal sample, or `None` when the sample is degenerate.
    fn fit_minimal(&self, sample: &[usize]) -> Option<Self::Model>;
    /// Every model of a minimal sample, appended to `out` (cleared by the caller). Override it for
    /// solvers with several solutions per sample (P3P); the default appends [`Self::fit_minimal`]'s.
    fn fit_minimal_all(&self, sample: &[usize], out: &mut Vec<Self::Model>) {
        out.extend(self.fit_minimal(sample));
    }
    /// Squared residual of datum `i` under `model`, in the squared units of [`RansacOptions::threshold`].
    fn residual_sq(&self, model: &Self::Model, i: usize) -> f64;
    /// A non-minimal fit on `inliers` (local optimisation), starting from `model`; `None` disables it.
    fn fit_nonminimal(&self, _model: &Self::Model, _inliers: &[usize]) -> Option<Self::Model> {
        None
    }
}

/// Settings of [`ransac`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacOptions {
    /// Inlier threshold on the residual (not squared), in the problem's residual units.
    pub threshold: f64,
    /// Probability of having drawn at least one all-inlier sample when the loop stops adaptively.
    pub confidence: f64,
    /// Hard cap on the number of minimal samples.
    pub max_iterations: usize,
    /// Minimal samples drawn at least, whatever the adaptive bound says.
    pub min_iterations: usize,
    /// Steps of iterated least squares in each local optimisation (0 disables it).
    pub lo_steps: usize,
    /// Seed of the sampler (ChaCha8).
    pub seed: u64,
}

impl Default for RansacOptions {
    fn default() -> Self {
        Self {
            threshold: 1.0,
            confidence: 0.999,
            max_iterations: 2000,
            min_iterations: 10,
            lo_steps: 4,
            seed: 0,
        }
    }
}

/// The outcome of [`ransac`].
#[derive(Debug, Clone, PartialEq)]
pub struct RansacResult<M> {
    /// The best model found (after local optimisation).
    pub model: M,
    /// Indices of the data with residual below the threshold, ascending.
    pub inliers: Vec<usize>,
    /// MSAC cost `Σ min(r², t²)` of the model (lower is better).
    pub cost: f64,
    /// Minimal samples drawn.
    pub iterations: usize,
}

/// MSAC cost and inlier count of `model`; the cost is `+∞` as soon as it exceeds `bound` (early exit: such a
/// model can never beat the best one).
fn msac_cost<P: RansacProblem>(problem: &P, model: &P::Model, t2: f64, bound: f64) -> (f64, usize) {
    let mut cost = 0.0;
    let mut count = 0;
    for i in 0..problem.num_data() {
        let r2 = problem.residual_sq(model, i);
        if r2 < t2 {
            cost += r2;
            count += 1;
        } else {
            cost += t2;
        }
        if cost > bound {
            return (f64::INFINITY, count);
        }
    }
    (cost, count)
}

fn collect_inliers<P: RansacProblem>(problem: &P, model: &P::Model, t2: f64, out: &mut Vec<usize>) {
    out.clear();
    out.extend((0..problem.num_data()).filter(|&i| problem.residual_sq(model, i) < t2));
}

/// Runs seeded MSAC with local optimisation; `None` when no minimal sample gave a model.
pub fn ransac<P: RansacProblem>(problem: &P, options: &RansacOptions) -> Option<RansacResult<P::Model>> {
    let n = problem.num_data();
    let s = problem.sample_size();
    assert!(s <= MAX_SAMPLE, "minimal sample size {s} exceeds MAX_SAMPLE");
    if n < s || s == 0 {
        return None;
    }
    let t2 = options.threshold * options.threshold;
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut sample = [0usize; MAX_SAMPLE];
    let mut best: Option<(P::Model, f64, usize)> = None;
    let mut inliers = Vec::with_capacity(n);
    let mut models = Vec::new();
    let mut bound = options.max_iterations;
    let mut iterations = 0;
    while iterations < bound.max(options.min_iterations).min(options.max_iterations) {
        iterations += 1;
        // A minimal sample without replacement (rejection; s ≪ n in practice).
        for j in 0..s {
            sample[j] = loop {
                let r = rng.random_range(0..n);
                if !sample[..j].contains(&r) {
                    break r;
                }
            };
        }
        models.clear();
        problem.fit_minimal_all(&sample[..s], &mut models);
        for model in models.drain(..) {
            let bound_cost = best.as_ref().map_or(f64::INFINITY, |b| b.1);
            let (cost, count) = msac_cost(problem, &model, t2, bound_cost);
            if best.is_some() && cost >= bound_cost {
                continue;
            }
            let mut candidate = (model, cost, count);
            // Local optimisation: iterated least squares on the inliers, threshold shrinking from 2t to t.
            for step in 0..options.lo_steps {
                let k = if step == 0 {
                    2.0
                } else if step == 1 {
                    1.5
                } else {
                    1.0
                };
                collect_inliers(problem, &candidate.0, k * k * t2, &mut inliers);
                if inliers.len() < s {
                    break;
                }
                let Some(refit) = problem.fit_nonminimal(&candidate.0, &inliers) else { break };
                let (c, m) = msac_cost(problem, &refit, t2, f64::INFINITY);
                if c < candidate.1 {
                    candidate = (refit, c, m);
                } else if step > 0 {
                    break;
                }
            }
            let w = candidate.2 as f64 / n as f64;
            best = Some(candidate);
            // Adaptive bound: samples needed to draw an all-inlier one with the given confidence.
            let p_good = w.powi(s as i32);
            bound = if p_good >= 1.0 - 1e-12 {
                0
            } else if p_good <= 0.0 {
                options.max_iterations
            } else {
                let k = (1.0 - options.confidence).ln() / (1.0 - p_good).ln();
                if k.is_finite() { k.ceil() as usize } else { options.max_iterations }
            };
        }
    }
    let (model, cost, _) = best?;
    collect_inliers(problem, &model, t2, &mut inliers);
    Some(RansacResult { model, inliers, cost, iterations })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Robust 2-D line fit `y = a x + b`: the minimal sample is two points.
    struct Line {
        pts: Vec<(f64, f64)>,
    }

    impl RansacProblem for Line {
        type Model = (f64, f64);
        fn num_data(&self) -> usize {
            self.pts.len()
        }
        fn sample_size(&self) -> usize {
            2
        }
        fn fit_minimal(&self, s: &[usize]) -> Option<(f64, f64)> {
            let (p, q) = (self.pts[s[0]], self.pts[s[1]]);
            if (q.0 - p.0).abs() < 1e-12 {
                return None;
            }
            let a = (q.1 - p.1) / (q.0 - p.0);
            Some((a, p.1 - a * p.0))
        }
        fn residual_sq(&self, m: &(f64, f64), i: usize) -> f64 {
            let (x, y) = self.pts[i];
            (y - m.0 * x - m.1).powi(2)
        }
        fn fit_nonminimal(&self, _m: &(f64, f64), inl: &[usize]) -> Option<(f64, f64)> {
            let n = inl.len() as f64;
            let (sx, sy) = inl.iter().fold((0.0, 0.0), |a, &i| (a.0 + self.pts[i].0, a.1 + self.pts[i].1));
            let (mx, my) = (sx / n, sy / n);
            let (sxx, sxy) = inl.iter().fold((0.0, 0.0), |a, &i| {
                let (x, y) = self.pts[i];
                (a.0 + (x - mx) * (x - mx), a.1 + (x - mx) * (y - my))
            });
            let a = sxy / sxx;
            Some((a, my - a * mx))
        }
    }

    #[test]
    fn finds_the_line_among_outliers_and_is_reproducible() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut pts = Vec::new();
        for i in 0..60 {
            let x = i as f64 * 0.1;
            if i % 5 < 2 {
                pts.push((x, rng.random_range(-20.0..20.0)));
            } else {
                pts.push((x, 2.0 * x - 1.0 + rng.random_range(-0.01..0.01)));
            }
        }
        let line = Line { pts };
        let opts = RansacOptions { threshold: 0.05, seed: 11, ..Default::default() };
        let r = ransac(&line, &opts).unwrap();
        assert!((r.model.0 - 2.0).abs() < 0.01 && (r.model.1 + 1.0).abs() < 0.05, "{:?}", r.model);
        let expected: Vec<usize> = (0..60).filter(|i| i % 5 >= 2).collect();
        for i in &expected {
            assert!(r.inliers.contains(i));
        }
        assert!(r.iterations < 200, "adaptive termination: {}", r.iterations);
        assert_eq!(ransac(&line, &opts), Some(r));
        assert!(ransac(&Line { pts: vec![(0.0, 0.0)] }, &opts).is_none());
    }
}
