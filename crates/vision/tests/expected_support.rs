//! The support a correct camera is expected to show (`vision::evidence::ExpectedSupport`) and the support floor
//! set from it (`Evidence::support_floor`), against a hand-computed case and a Monte Carlo of edge samples with
//! the stated hit chances.

use rand::{RngExt, SeedableRng};
use vision::evidence::{Evidence, EvidenceParams, ExpectedSupport, edge_hit_chance};

/// Edge parts as (summed weight `W_i`, samples read `n_i`, hit chance `h_i`).
type Part = (f64, usize, f64);

fn expected(parts: &[Part], n_eff: f64) -> (f64, f64) {
    let mut e = ExpectedSupport::default();
    for &(w, n, h) in parts {
        e.add(w, n, h, n_eff);
    }
    e.mean_sd(parts.iter().map(|p| p.0).sum())
}

#[test]
fn a_hand_computed_case() {
    // W = 15; sum W h = 10 * 0.9 + 5 * 0.5 = 11.5; variance 10^2 * 0.09 / min(20, 12) + 5^2 * 0.25 / 4 = 2.3125.
    let (mean, sd) = expected(&[(10.0, 20, 0.9), (5.0, 4, 0.5)], 12.0);
    assert!((mean - 11.5 / 15.0).abs() < 1e-12, "{mean}");
    assert!((sd - 2.3125f64.sqrt() / 15.0).abs() < 1e-12, "{sd}");
    assert_eq!(ExpectedSupport::default().mean_sd(0.0), (0.0, 0.0));
}

#[test]
fn the_hit_chance_is_the_edge_or_the_null() {
    // q + (1 - q) p0 = 0.6 + 0.4 * 0.1.
    assert!((edge_hit_chance(0.1, 0.6) - 0.64).abs() < 1e-12);
    // The null clamped to [1e-3, 0.95] as edge_llr clamps it, the chance to [p0, 0.999].
    assert!((edge_hit_chance(0.0, 0.0) - 1e-3).abs() < 1e-15);
    assert!((edge_hit_chance(0.5, 1.0) - 0.999).abs() < 1e-15);
}

/// Mean and standard deviation over `trials` of the weighted support of `parts`, each part's `n_i` samples
/// drawn as `min(n_i, n_eff)` independent hits of chance `h_i`, each repeated over its share of the samples
/// (a part's samples correlated in blocks, as the effective sample count supposes).
fn monte_carlo(parts: &[Part], n_eff: usize, trials: usize) -> (f64, f64) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
    let total: f64 = parts.iter().map(|p| p.0).sum();
    let (mut s1, mut s2) = (0.0, 0.0);
    for _ in 0..trials {
        let mut hits = 0.0;
        for &(w, n, h) in parts {
            let independent = n.min(n_eff);
            let per_sample = w / n as f64;
            for i in 0..independent {
                // Sample i of the independent ones stands for the samples j with j * independent / n == i.
                let share = (0..n).filter(|j| j * independent / n == i).count();
                if rng.random::<f64>() < h {
                    hits += per_sample * share as f64;
                }
            }
        }
        let support = hits / total;
        s1 += support;
        s2 += support * support;
    }
    let mean = s1 / trials as f64;
    (mean, (s2 / trials as f64 - mean * mean).sqrt())
}

#[test]
fn the_expectation_and_its_spread_match_a_monte_carlo_of_edge_samples() {
    let n_eff = 12;
    let cases: [&[Part]; 2] = [
        // Parts of independent samples (n_i <= n_eff).
        &[(6.0, 12, 0.9), (3.0, 8, 0.6), (1.5, 5, 0.3)],
        // A long part of 36 samples in blocks of 3 (12 independent ones) beside a short faint one.
        &[(9.0, 36, 0.8), (2.0, 6, 0.45)],
    ];
    let trials = 40_000;
    for parts in cases {
        let (mean, sd) = expected(parts, n_eff as f64);
        let (mc_mean, mc_sd) = monte_carlo(parts, n_eff, trials);
        // The Monte Carlo mean's standard error is sd / sqrt(trials); its sd's about sd / sqrt(2 trials).
        assert!((mc_mean - mean).abs() < 5.0 * sd / (trials as f64).sqrt(), "{mc_mean} vs {mean}");
        assert!((mc_sd - sd).abs() < 0.02 * sd, "{mc_sd} vs {sd}");
    }
}

#[test]
fn the_floor_lies_two_sd_under_the_expectation_between_the_null_support_and_the_fixed_floor() {
    let p = EvidenceParams::default();
    let ev = |expected_support, support_sd| Evidence {
        expected_support,
        support_sd,
        weight: 10.0,
        ..Evidence::default()
    };
    // 0.80 - 2 * 0.02.
    assert!((ev(0.80, 0.02).support_floor(&p) - 0.76).abs() < 1e-12);
    // A high expectation keeps the fixed floor; a low one stops at the null support.
    assert_eq!(ev(0.95, 0.01).support_floor(&p), p.min_support);
    assert_eq!(ev(0.75, 0.05).support_floor(&p), p.null_support);
    // No weight, or support_sd 0: the fixed floor.
    assert_eq!(Evidence { weight: 0.0, ..ev(0.5, 0.0) }.support_floor(&p), p.min_support);
    let fixed = EvidenceParams { support_sd: 0.0, ..p };
    assert_eq!(ev(0.80, 0.02).support_floor(&fixed), p.min_support);
    let at = |support| Evidence { support, ..ev(0.80, 0.02) };
    assert!(at(0.761).at_the_floor(&p) && !at(0.75).at_the_floor(&p) && !at(0.80).at_the_floor(&fixed));
}
