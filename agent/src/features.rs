//! The actor's and critics' input features, one definition for training and deployment.

use serde::{Deserialize, Serialize};

/// What the networks see of an observation: running mean and variance (Welford), so inputs reach
/// them near unit scale, after, when `relative_prices` says where they start, the look-ahead
/// prices as z-scores within their own window, (C_e(t+h) − mean) / (std + 1 £/MWh). That is what
/// a price rule looks at, and it does not move when a whole season's prices are higher or lower
/// than the training days' (the test period's are). One place for both, so training, the
/// replay's batches and the deployed actor see the same inputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObsNorm {
    pub count: f64,
    pub mean: Vec<f64>,
    pub m2: Vec<f64>,
    #[serde(default)]
    pub relative_prices: Option<usize>,
}

impl ObsNorm {
    pub fn new(dim: usize, relative_prices: Option<usize>) -> Self {
        ObsNorm { count: 0.0, mean: vec![0.0; dim], m2: vec![0.0; dim], relative_prices }
    }

    /// The observation with its prices made relative (a copy only when they are).
    fn features<'a>(&self, x: &'a [f64]) -> std::borrow::Cow<'a, [f64]> {
        let Some(at) = self.relative_prices else { return x.into() };
        let mut f = x.to_vec();
        let w = &mut f[at..at + sa2co_sim::scenario::PRICE_HORIZON];
        let n = w.len() as f64;
        let mean = w.iter().sum::<f64>() / n;
        let std = (w.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / n).sqrt();
        for p in w.iter_mut() {
            *p = (*p - mean) / (std + 1.0);
        }
        f.into()
    }

    pub fn update(&mut self, x: &[f64]) {
        let x = self.features(x);
        self.count += 1.0;
        for ((m, s), &v) in self.mean.iter_mut().zip(&mut self.m2).zip(x.iter()) {
            let d = v - *m;
            *m += d / self.count;
            *s += d * (v - *m);
        }
    }

    /// Normalised copy, clipped to ±10 standard deviations; features that never varied pass through centred.
    pub fn apply(&self, x: &[f64], out: &mut Vec<f32>) {
        out.clear();
        let x = self.features(x);
        for ((&v, &m), &s) in x.iter().zip(&self.mean).zip(&self.m2) {
            let var = if self.count > 1.0 { s / (self.count - 1.0) } else { 0.0 };
            let sd = if var > 1e-12 { var.sqrt() } else { 1.0 };
            out.push((((v - m) / sd).clamp(-10.0, 10.0)) as f32);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa2co_sim::scenario::PRICE_HORIZON;

    /// Relative prices: a window shifted by a constant looks the same to the networks, the other
    /// features are untouched, and the z-scores of a window sum to zero.
    #[test]
    fn relative_prices_do_not_see_a_shift_of_the_whole_window() {
        let at = 3;
        let dim = at + PRICE_HORIZON + 2;
        let obs = |shift: f64| -> Vec<f64> {
            let mut o = vec![0.5, -1.0, 2.0];
            o.extend((0..PRICE_HORIZON).map(|h| 30.0 + shift + 10.0 * ((h as f64) * 0.7).sin()));
            o.extend([4.0, 5.0]);
            o
        };
        let (a, b) = (obs(0.0), obs(-45.0));
        let rel = ObsNorm::new(dim, Some(at));
        let fa = rel.features(&a);
        assert_eq!(&fa[..at], &a[..at]);
        assert_eq!(&fa[at + PRICE_HORIZON..], &a[at + PRICE_HORIZON..]);
        let fb = rel.features(&b);
        for (x, y) in fa.iter().zip(fb.iter()) {
            assert!((x - y).abs() < 1e-12, "{x} vs {y}");
        }
        assert!(fa[at..at + PRICE_HORIZON].iter().sum::<f64>().abs() < 1e-9);
        // The cheapest hour of the window is the most negative feature.
        let cheapest = (0..PRICE_HORIZON).min_by(|&i, &j| a[at + i].total_cmp(&a[at + j])).unwrap();
        let lowest = (0..PRICE_HORIZON).min_by(|&i, &j| fa[at + i].total_cmp(&fa[at + j])).unwrap();
        assert_eq!(cheapest, lowest);
        let raw = ObsNorm::new(dim, None);
        assert_eq!(&*raw.features(&b), &b[..], "the paper's setting leaves the observation as it is");
    }
}
