//! Argument types shared by several subcommands.

use std::str::FromStr;

/// `BUS=P_MW[,Q_MVAR]`: generation added at a bus (1-based), unity power factor unless Q is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inject {
    pub bus: usize,
    pub p_mw: f64,
    pub q_mvar: f64,
}

impl FromStr for Inject {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (bus, pq) = s.split_once('=').ok_or_else(|| format!("'{s}': expected BUS=P_MW[,Q_MVAR]"))?;
        let bus: usize = bus.trim().parse().map_err(|_| format!("'{s}': bus '{bus}' is not a bus number"))?;
        let mut it = pq.split(',');
        let num = |x: Option<&str>, what: &str| -> Result<f64, String> {
            let x = x.unwrap_or("0").trim();
            let v: f64 = x.parse().map_err(|_| format!("'{s}': {what} '{x}' is not a number"))?;
            v.is_finite().then_some(v).ok_or_else(|| format!("'{s}': {what} must be finite"))
        };
        let p_mw = num(it.next(), "P")?;
        let q_mvar = num(it.next(), "Q")?;
        if it.next().is_some() {
            return Err(format!("'{s}': expected BUS=P_MW[,Q_MVAR]"));
        }
        Ok(Inject { bus, p_mw, q_mvar })
    }
}

/// `BUS=PMAX_MW`: an ESS at a bus (1-based) whose power may lie anywhere in ±PMAX.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EssAt {
    pub bus: usize,
    pub p_max_mw: f64,
}

impl FromStr for EssAt {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (bus, p) = s.split_once('=').ok_or_else(|| format!("'{s}': expected BUS=PMAX_MW"))?;
        let bus: usize = bus.trim().parse().map_err(|_| format!("'{s}': bus '{bus}' is not a bus number"))?;
        let p_max_mw: f64 = p.trim().parse().map_err(|_| format!("'{s}': PMAX '{p}' is not a number"))?;
        if !(p_max_mw.is_finite() && p_max_mw >= 0.0) {
            return Err(format!("'{s}': PMAX must be a finite non-negative MW value"));
        }
        Ok(EssAt { bus, p_max_mw })
    }
}

/// Adds injections to a network's base case, refusing unknown buses.
pub fn apply_injections(net: &sa2co_sim::Network, inj: &mut sa2co_sim::powerflow::Injections, list: &[Inject]) -> anyhow::Result<()> {
    for x in list {
        let i = net.bus_index(x.bus).ok_or_else(|| anyhow::anyhow!("--inject {}: bus {} is not in {} (buses 1..{})", x.bus, x.bus, net.file, net.n_bus()))?;
        inj.add(i, x.p_mw, x.q_mvar);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_refuses() {
        assert_eq!("18=0.2".parse::<Inject>().unwrap(), Inject { bus: 18, p_mw: 0.2, q_mvar: 0.0 });
        assert_eq!("5=-0.1,0.05".parse::<Inject>().unwrap(), Inject { bus: 5, p_mw: -0.1, q_mvar: 0.05 });
        assert!("x=1".parse::<Inject>().unwrap_err().contains("bus 'x'"));
        assert!("3=a".parse::<Inject>().unwrap_err().contains("P 'a'"));
        assert!("3".parse::<Inject>().is_err());
        assert_eq!("18=0.2".parse::<EssAt>().unwrap(), EssAt { bus: 18, p_max_mw: 0.2 });
        assert!("18=-0.2".parse::<EssAt>().unwrap_err().contains("non-negative"));
        assert!("18=0.2,1".parse::<EssAt>().unwrap_err().contains("PMAX '0.2,1'"));
        assert!("b=0.2".parse::<EssAt>().unwrap_err().contains("bus 'b'"));
        assert!("18".parse::<EssAt>().is_err());
    }
}
