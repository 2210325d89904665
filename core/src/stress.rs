//! A seasonal stress on a scenario's series, as every command and every process of a run takes it.

/// `--load-scale X` and `--renewable-scale X`: every hour's load, and every hour's wind and solar
/// output, multiplied by X after the scenario's own scaling. For stress tests on held-out days;
/// never a way to select settings.
#[derive(clap::Args, Debug, Clone, Copy, PartialEq)]
pub struct StressArgs {
    /// Multiplies every hour's load (P and Q) of the scenario's series.
    #[arg(long, value_name = "X", default_value_t = 1.0)]
    pub load_scale: f64,
    /// Multiplies every hour's wind and solar output of the scenario's series.
    #[arg(long, value_name = "X", default_value_t = 1.0)]
    pub renewable_scale: f64,
}

impl Default for StressArgs {
    fn default() -> Self {
        StressArgs { load_scale: 1.0, renewable_scale: 1.0 }
    }
}

impl StressArgs {
    /// The flags that give this stress to another process (none when there is no stress).
    pub fn to_args(&self) -> Vec<String> {
        let mut v = Vec::new();
        for (flag, x) in [("--load-scale", self.load_scale), ("--renewable-scale", self.renewable_scale)] {
            if x != 1.0 {
                // Rust's shortest round-trip form: the process parses back the same bits.
                v.extend([flag.to_string(), format!("{x:?}")]);
            }
        }
        v
    }

    pub fn is_none(&self) -> bool {
        *self == StressArgs::default()
    }
}
