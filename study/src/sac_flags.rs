//! The SAC settings `sa2co train` and `sa2co reproduce` share: one definition of each flag, so a
//! reproduce run trains exactly what `train` with the same flags would, and refuses a run
//! folder made with other settings.

use sa2co_agent::train::SacConfig;
use sa2co_sim::env::ObsLayout;

#[derive(clap::Args, Debug, Clone, Copy, PartialEq)]
pub struct LearnerArgs {
    /// Hidden units per layer of actor and critics (Table II: 512).
    #[arg(long, default_value_t = SacConfig::default().hidden)]
    pub hidden: i64,
    /// Uniform-random steps before learning starts.
    #[arg(long, default_value_t = SacConfig::default().warmup)]
    pub warmup: usize,
    /// The critics learn this multiple of eq. 14's reward (the paper: 1).
    #[arg(long, default_value_t = SacConfig::default().reward_scale)]
    pub reward_scale: f64,
    /// The entropy temperature before its first update (the paper: 1).
    #[arg(long, default_value_t = SacConfig::default().alpha_init)]
    pub alpha_init: f64,
    /// The networks see the look-ahead prices relative to their own window (z-scores) instead
    /// of as they are (the paper).
    #[arg(long)]
    pub relative_prices: bool,
    /// With --relative-prices: the window as effective prices against its mean, (C_r + C_e(t+h))
    /// / (C_r + mean) − 1, instead of z-scores, so the networks see whether a spread pays for
    /// the losses at the season's price level.
    #[arg(long, requires = "relative_prices")]
    pub effective_prices: bool,
}

impl LearnerArgs {
    /// The settings for a scenario whose observations have `layout` and whose grid tariff is `c_r` (£/MWh).
    pub fn sac(&self, layout: ObsLayout, c_r: f64) -> anyhow::Result<SacConfig> {
        anyhow::ensure!(self.hidden > 0, "--hidden must be positive, got {}", self.hidden);
        anyhow::ensure!(self.reward_scale.is_finite() && self.reward_scale > 0.0, "--reward-scale must be a positive number, got {}", self.reward_scale);
        anyhow::ensure!(self.alpha_init.is_finite() && self.alpha_init > 0.0, "--alpha-init must be a positive number, got {}", self.alpha_init);
        Ok(SacConfig {
            hidden: self.hidden,
            warmup: self.warmup,
            reward_scale: self.reward_scale,
            alpha_init: self.alpha_init,
            relative_prices: self.relative_prices.then(|| layout.prices().start),
            effective_prices: self.effective_prices.then_some(c_r),
            ..SacConfig::default()
        })
    }

    /// The same settings as `sa2co train` flags.
    pub fn to_args(&self) -> Vec<String> {
        let f = |k: &str, v: String| [format!("--{k}"), v];
        let mut a = [
            f("hidden", self.hidden.to_string()),
            f("warmup", self.warmup.to_string()),
            f("reward-scale", self.reward_scale.to_string()),
            f("alpha-init", self.alpha_init.to_string()),
        ]
        .concat();
        if self.relative_prices {
            a.push("--relative-prices".into());
        }
        if self.effective_prices {
            a.push("--effective-prices".into());
        }
        a
    }

    /// How a run's own settings differ from these, in flag terms (empty when they agree).
    pub fn differences(&self, run: &SacConfig) -> Vec<String> {
        let mut d = Vec::new();
        let mut check = |flag: &str, ours: String, theirs: String| {
            if ours != theirs {
                d.push(format!("--{flag} {theirs} (not {ours})"));
            }
        };
        check("hidden", self.hidden.to_string(), run.hidden.to_string());
        check("warmup", self.warmup.to_string(), run.warmup.to_string());
        check("reward-scale", self.reward_scale.to_string(), run.reward_scale.to_string());
        check("alpha-init", self.alpha_init.to_string(), run.alpha_init.to_string());
        check("relative-prices", self.relative_prices.to_string(), run.relative_prices.is_some().to_string());
        check("effective-prices", self.effective_prices.to_string(), run.effective_prices.is_some().to_string());
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        l: LearnerArgs,
    }

    #[test]
    fn the_flags_reproduce_passes_parse_back_to_the_same_settings() {
        let layout = ObsLayout { n_bus: 33, n_ess: 4, n_wt: 3, n_pv: 3 };
        let l = LearnerArgs { hidden: 64, warmup: 10, reward_scale: 10.0, alpha_init: 0.1, relative_prices: true, effective_prices: true };
        let back = Cli::parse_from(std::iter::once("x".to_string()).chain(l.to_args())).l;
        assert_eq!(back, l);
        assert!(l.differences(&back.sac(layout, 35.0).unwrap()).is_empty());
        // 33 loads, P_r, 4 x (P_ESS, SoE, P_min, P_max): the prices start at 50.
        assert_eq!(l.sac(layout, 35.0).unwrap().relative_prices, Some(50));
        let paper = Cli::parse_from(["x"]).l;
        assert_eq!(paper.sac(layout, 35.0).unwrap(), SacConfig::default(), "no flags: Table II's settings");
        assert_eq!(paper.differences(&l.sac(layout, 35.0).unwrap()).len(), 6);
        assert!(LearnerArgs { reward_scale: 0.0, ..l }.sac(layout, 35.0).unwrap_err().to_string().contains("--reward-scale"));
    }
}
