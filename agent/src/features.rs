//! The actor's and critics' input features, one definition for training and deployment.

use serde::{Deserialize, Serialize};

/// What the networks see of an observation: running mean and variance (Welford), so inputs reach
/// them near unit scale, after, when `relative_prices` says where they start, the look-ahead
/// prices as z-scores within their own window, (C_e(t+h) − mean) / (std + 1 £/MWh). That is what
/// a price rule looks at, and it does not move when a whole season's prices are higher or lower
/// than the training days' (the test period's are). With `effective_prices` (the grid tariff
/// C_r, £/MWh) the window is instead (C_r + C_e(t+h)) / (C_r + mean) − 1: what an hour of
/// charging costs against the window's average, which is what decides whether a spread pays for
/// the ESS's losses; a z-score looks the same for a £5 and a £50 spread. One place for all, so
/// training, the replay's batches and the deployed actor see the same inputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObsNorm {
    pub count: f64,
    pub mean: Vec<f64>,
    pub m2: Vec<f64>,
    #[serde(default)]
    pub relative_prices: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effective_prices: Option<f64>,
}

impl ObsNorm {
    pub fn new(dim: usize, relative_prices: Option<usize>, effective_prices: Option<f64>) -> Self {
        ObsNorm { count: 0.0, mean: vec![0.0; dim], m2: vec![0.0; dim], relative_prices, effective_prices }
    }

    /// The observation with its prices made relative (a copy only when they are).
    fn features<'a>(&self, x: &'a [f64]) -> std::borrow::Cow<'a, [f64]> {
        let Some(at) = self.relative_prices else { return x.into() };
        let mut f = x.to_vec();
        let w = &mut f[at..at + sa2co_sim::scenario::PRICE_HORIZON];
        let n = w.len() as f64;
        let mean = w.iter().sum::<f64>() / n;
        match self.effective_prices {
            Some(c_r) => {
                for p in w.iter_mut() {
                    *p = (c_r + *p) / (c_r + mean) - 1.0;
                }
            }
            None => {
                let std = (w.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / n).sqrt();
                for p in w.iter_mut() {
                    *p = (*p - mean) / (std + 1.0);
                }
            }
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
        let rel = ObsNorm::new(dim, Some(at), None);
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
        let raw = ObsNorm::new(dim, None, None);
        assert_eq!(&*raw.features(&b), &b[..], "the paper's setting leaves the observation as it is");
    }

    /// Effective prices: an hour costing C_r + C_e against the window's mean, so that scaling
    /// C_r and every C_e by one factor leaves the features as they are, while the spread of the
    /// energy prices alone moves them in proportion; a z-score barely sees that spread.
    #[test]
    fn effective_prices_see_the_spread_against_the_whole_price() {
        let at = 1;
        let dim = at + PRICE_HORIZON;
        let shape = |h: usize| ((h as f64) * 0.7).sin();
        let mean_shape = (0..PRICE_HORIZON).map(shape).sum::<f64>() / PRICE_HORIZON as f64;
        let obs = |level: f64, spread: f64| -> Vec<f64> { std::iter::once(0.5).chain((0..PRICE_HORIZON).map(|h| level + spread * shape(h))).collect() };
        let c_r = 35.0;
        let f = |norm: &ObsNorm, o: &[f64]| norm.features(o)[at..].to_vec();
        let (base, doubled) = (ObsNorm::new(dim, Some(at), Some(c_r)), ObsNorm::new(dim, Some(at), Some(2.0 * c_r)));
        for (x, y) in f(&base, &obs(30.0, 10.0)).iter().zip(f(&doubled, &obs(60.0, 20.0))) {
            assert!((x - y).abs() < 1e-12, "scaled together: {x} vs {y}");
        }
        for spread in [10.0, 5.0] {
            for (h, x) in f(&base, &obs(30.0, spread)).iter().enumerate() {
                let closed = spread * (shape(h) - mean_shape) / (c_r + 30.0 + spread * mean_shape);
                assert!((x - closed).abs() < 1e-12, "spread {spread}, hour {h}: {x} vs {closed}");
            }
        }
        let z = ObsNorm::new(dim, Some(at), None);
        let (wide, narrow) = (f(&z, &obs(30.0, 10.0)), f(&z, &obs(30.0, 5.0)));
        assert!(wide.iter().zip(&narrow).all(|(w, n)| (w - n).abs() <= 0.2 * w.abs() + 1e-12), "z-scores of a halved spread stay within 20 %");
    }
}
