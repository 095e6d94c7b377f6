//! A contrario validation: the number of false alarms of a segment (Desolneux, Moisan, Morel; as in LSD).

/// Probability that a random gradient direction agrees with a given one within 22.5 degrees (polarity kept).
pub(crate) const P_ALIGNED: f64 = 1.0 / 8.0;

/// cos(22.5 deg).
pub(crate) const COS_TAU: f64 = 0.923_879_532_511_286_7;

/// Precomputed log-factorials and the number of tests for one image size.
#[derive(Debug, Default)]
pub(crate) struct Nfa {
    ln_fact: Vec<f64>,
    log10_tests: f64,
    size: (usize, usize),
}

impl Nfa {
    /// Prepares the tables for a `w x h` image (does nothing when the size is unchanged).
    pub fn prepare(&mut self, w: usize, h: usize) {
        if self.size == (w, h) && !self.ln_fact.is_empty() {
            return;
        }
        self.size = (w, h);
        // Segments are sampled at unit steps: at most the diagonal plus the two ends.
        let nmax = ((w * w + h * h) as f64).sqrt() as usize + 4;
        self.ln_fact.clear();
        self.ln_fact.push(0.0);
        let mut acc = 0.0;
        for i in 1..=nmax {
            acc += (i as f64).ln();
            self.ln_fact.push(acc);
        }
        // Potential segments: any pair of pixels, (w h)^2.
        self.log10_tests = 2.0 * ((w * h) as f64).log10();
    }

    /// log10 NFA of a segment with `k` aligned pixels out of `n`.
    pub fn log_nfa(&self, n: usize, k: usize) -> f64 {
        if n == 0 || n >= self.ln_fact.len() {
            return f64::INFINITY;
        }
        self.log10_tests + log10_binomial_tail(&self.ln_fact, n, k, P_ALIGNED)
    }
}

/// log10 of P[X >= k] for X ~ Binomial(n, p), using a table of ln(i!) with at least n + 1 entries.
pub(crate) fn log10_binomial_tail(ln_fact: &[f64], n: usize, k: usize, p: f64) -> f64 {
    if k == 0 {
        return 0.0;
    }
    if k > n {
        return f64::NEG_INFINITY;
    }
    let ln_term = |i: usize| {
        ln_fact[n] - ln_fact[i] - ln_fact[n - i] + i as f64 * p.ln() + (n - i) as f64 * (1.0 - p).ln()
    };
    let first = ln_term(k);
    // Sum the remaining terms relative to the first: ratio t_{i+1}/t_i = (n - i)/(i + 1) * p/(1 - p).
    let q = p / (1.0 - p);
    let mut rel = 1.0;
    let mut sum = 1.0;
    for i in k..n {
        rel *= (n - i) as f64 / (i + 1) as f64 * q;
        sum += rel;
        if rel < 1e-12 * sum {
            break;
        }
    }
    (first + sum.ln()) / std::f64::consts::LN_10
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(n: usize) -> Vec<f64> {
        let mut t = vec![0.0];
        let mut acc = 0.0;
        for i in 1..=n {
            acc += (i as f64).ln();
            t.push(acc);
        }
        t
    }

    #[test]
    fn tail_matches_direct_sum() {
        let t = table(60);
        for &(n, k, p) in
            &[(10usize, 3usize, 0.125f64), (40, 20, 0.125), (60, 60, 0.125), (25, 1, 0.3), (7, 7, 0.5)]
        {
            let mut direct = 0.0;
            for i in k..=n {
                let c = (t[n] - t[i] - t[n - i]).exp();
                direct += c * p.powi(i as i32) * (1.0 - p).powi((n - i) as i32);
            }
            let got = log10_binomial_tail(&t, n, k, p);
            assert!((got - direct.log10()).abs() < 1e-9, "n={n} k={k}: {got} vs {}", direct.log10());
        }
        assert_eq!(log10_binomial_tail(&t, 10, 0, 0.125), 0.0);
        assert_eq!(log10_binomial_tail(&t, 10, 11, 0.125), f64::NEG_INFINITY);
    }

    #[test]
    fn fully_aligned_segment_needs_about_thirteen_pixels_on_vga() {
        let mut nfa = Nfa::default();
        nfa.prepare(640, 480);
        assert!(nfa.log_nfa(12, 12) > 0.0);
        assert!(nfa.log_nfa(13, 13) < 0.0);
        // Random directions: k ~ n/8 is never meaningful.
        assert!(nfa.log_nfa(400, 50) > 0.0);
    }
}
