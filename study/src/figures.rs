//! The figures of `sa2co reproduce`, each as PNG and SVG: training reward (the paper's Fig. 4),
//! four representative test days (Fig. 5; Fig. 9 for the 118-node feeder), voltages of the
//! high-risk buses (Fig. 6) and unsafe proposals during training (Fig. 7).

use crate::eval::TraceRow;
use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use sa2co_agent::train::EpisodeMetrics;
use sa2co_sim::Scenario;
use std::path::Path;

const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const COLORS: [RGBColor; 6] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189), RGBColor(255, 127, 14), RGBColor(23, 190, 207)];

const LIGHT: RGBColor = RGBColor(238, 238, 238);

fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}

fn draw_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing a figure: {e:?}")
}

/// The legend box of a chart (primary and secondary series alike).
macro_rules! legend {
    ($chart:expr, $pos:expr, $size:expr) => {
        $chart.configure_series_labels().position($pos).background_style(WHITE.mix(0.85)).border_style(BLACK).label_font(("sans-serif", $size)).draw().map_err(draw_err)?
    };
}

/// A figure drawn the same way on any backend.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>;
}

/// Writes `<stem>.png` and `<stem>.svg`.
fn render(fig: &impl Figure, out: &Path, stem: &str, size: (u32, u32)) -> Result<()> {
    let png = out.join(format!("{stem}.png"));
    let svg = out.join(format!("{stem}.svg"));
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        fig.draw(&root)?;
        root.present().map_err(draw_err)?;
    }
    let root = SVGBackend::new(&svg, size).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err)?;
    fig.draw(&root)?;
    root.present().map_err(draw_err)?;
    Ok(())
}

fn mean_std(runs: &[Vec<f64>], e: usize) -> (f64, f64) {
    let xs: Vec<f64> = runs.iter().filter_map(|r| r.get(e).copied()).collect();
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = if xs.len() > 1 { xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (m, v.sqrt())
}

/// Per-episode curves of several algorithms, mean ± std over seeds; with `zoom`, a second panel
/// from a fifth of the schedule on, where the first episodes' scale would flatten the rest.
struct Curves<'a> {
    title: String,
    y_label: &'a str,
    series: Vec<(String, Vec<Vec<f64>>)>,
    band: bool,
    zoom: bool,
    legend_at: SeriesLabelPosition,
}

impl Curves<'_> {
    fn episodes(&self) -> usize {
        self.series.iter().flat_map(|(_, r)| r.iter().map(Vec::len)).max().unwrap_or(1)
    }

    /// Episodes `first..=last` (1-based) on one panel.
    fn panel<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>, first: usize, caption: &str) -> Result<()> {
        let last = self.episodes();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (_, runs) in &self.series {
            for e in first - 1..last {
                let (m, s) = mean_std(runs, e);
                let s = if self.band { s } else { 0.0 };
                if m.is_finite() {
                    lo = lo.min(m - s);
                    hi = hi.max(m + s);
                }
            }
        }
        if !(lo < hi) {
            (lo, hi) = (lo.min(0.0) - 1.0, hi.max(0.0) + 1.0);
        }
        let pad = 0.03 * (hi - lo);
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(first as f64..last.max(first + 1) as f64, (lo - pad)..(hi + pad))
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .x_desc("training episode (480 h each)")
            .y_desc(self.y_label)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| if (hi - lo) >= 20.0 { format!("{y:.0}") } else { format!("{y:.1}") })
            .light_line_style(LIGHT)
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(draw_err)?;
        for (i, (name, runs)) in self.series.iter().enumerate() {
            let c = color(i);
            let stats: Vec<(f64, f64, f64)> = (first - 1..last)
                .map(|e| {
                    let (m, s) = mean_std(runs, e);
                    (e as f64 + 1.0, m, s)
                })
                .filter(|p| p.1.is_finite())
                .collect();
            if self.band && runs.len() > 1 {
                let mut poly: Vec<(f64, f64)> = stats.iter().map(|&(x, m, s)| (x, m + s)).collect();
                poly.extend(stats.iter().rev().map(|&(x, m, s)| (x, m - s)));
                chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18).filled()))).map_err(draw_err)?;
            }
            let label = if runs.len() > 1 { format!("{name} (mean of {} seeds{})", runs.len(), if self.band { " ± std" } else { "" }) } else { name.clone() };
            chart
                .draw_series(LineSeries::new(stats.iter().map(|&(x, m, _)| (x, m)), c.stroke_width(2)))
                .map_err(draw_err)?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
        }
        legend!(chart, self.legend_at.clone(), 14);
        Ok(())
    }
}

impl Figure for Curves<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let (title, body) = root.split_vertically(36);
        title.titled(&self.title, ("sans-serif", 22)).map_err(draw_err)?;
        let first_zoomed = (self.episodes() / 5).max(2);
        if self.zoom && self.episodes() > first_zoomed {
            let (left, right) = body.split_horizontally(body.dim_in_pixel().0 / 2);
            self.panel(&left, 1, "all episodes")?;
            self.panel(&right, first_zoomed, &format!("from episode {first_zoomed}"))
        } else {
            self.panel(&body, 1, "")
        }
    }
}

/// A representative day of the test period and why it was picked.
pub struct Day {
    pub label: &'static str,
    pub index: usize,
    pub why: String,
}

/// Picks the four days of Fig. 5 from a trace: the lowest negative price, the least wind, the
/// flattest price, and (of the rest) the day closest to the period's medians of price spread
/// and wind — the "normal" day.
pub fn pick_days(trace: &[TraceRow]) -> Vec<Day> {
    let days = trace.len() / 24;
    let day = |d: usize| &trace[d * 24..(d + 1) * 24];
    let min_price: Vec<f64> = (0..days).map(|d| day(d).iter().map(|r| r.price).fold(f64::INFINITY, f64::min)).collect();
    let spread: Vec<f64> = (0..days).map(|d| day(d).iter().map(|r| r.price).fold(f64::NEG_INFINITY, f64::max) - min_price[d]).collect();
    let wind: Vec<f64> = (0..days).map(|d| day(d).iter().map(|r| r.wt_mw).sum::<f64>() / 24.0).collect();
    let date = |d: usize| trace[d * 24].time[..10].to_string();
    let negative = (0..days).filter(|&d| min_price[d] < 0.0).count();
    let mut out: Vec<Day> = Vec::new();
    let taken = |out: &Vec<Day>, d: usize| out.iter().any(|x| x.index == d);
    let best = |out: &Vec<Day>, key: &dyn Fn(usize) -> f64| (0..days).filter(|&d| !taken(out, d)).min_by(|&a, &b| key(a).total_cmp(&key(b)));
    if let Some(d) = best(&out, &|d| min_price[d]).filter(|&d| min_price[d] < 0.0) {
        out.push(Day {
            label: "negative prices",
            index: d,
            why: format!("{}: the lowest price of the {negative} days with a negative price ({:.2} £/MWh)", date(d), min_price[d]),
        });
    }
    if let Some(d) = best(&out, &|d| wind[d]) {
        out.push(Day { label: "wind shortage", index: d, why: format!("{}: the least wind of the period (mean {:.3} MW from all WT)", date(d), wind[d]) });
    }
    if let Some(d) = best(&out, &|d| spread[d]) {
        out.push(Day { label: "flat price", index: d, why: format!("{}: the smallest daily price spread ({:.2} £/MWh)", date(d), spread[d]) });
    }
    let median = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s[s.len() / 2]
    };
    let (ms, mw) = (median(&spread), median(&wind));
    let (ss, sw) = (spread.iter().map(|x| (x - ms).abs()).sum::<f64>() / days as f64, wind.iter().map(|x| (x - mw).abs()).sum::<f64>() / days as f64);
    if let Some(d) = best(&out, &|d| (spread[d] - ms).abs() / ss.max(1e-9) + (wind[d] - mw).abs() / sw.max(1e-9)) {
        out.insert(
            0,
            Day {
                label: "normal day",
                index: d,
                why: format!("{}: price spread ({:.2} £/MWh) and mean wind ({:.3} MW) closest to the period's medians ({ms:.2}, {mw:.3})", date(d), spread[d], wind[d]),
            },
        );
    }
    out
}

/// Fig. 5 / Fig. 9: per day, load and renewables above; price and every ESS's SoE below.
struct Days<'a> {
    title: String,
    trace: &'a [TraceRow],
    days: &'a [Day],
    ess: Vec<String>,
    soe_range: (f64, f64),
}

impl Figure for Days<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let (title, body) = root.split_vertically(40);
        title.titled(&self.title, ("sans-serif", 22)).map_err(draw_err)?;
        let cols = body.split_evenly((2, self.days.len().max(1)));
        let rows: Vec<&[TraceRow]> = self.days.iter().map(|d| &self.trace[d.index * 24..(d.index + 1) * 24]).collect();
        let power_max = rows.iter().flat_map(|r| r.iter().map(|x| x.load_mw.max(x.wt_mw).max(x.pv_mw))).fold(0.0, f64::max) * 1.1;
        let (pmin, pmax) = rows.iter().flat_map(|r| r.iter().map(|x| x.price)).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p), b.max(p)));
        let pad = 0.1 * (pmax - pmin).max(1.0);
        let n = self.days.len();
        for (j, (day, rows)) in self.days.iter().zip(&rows).enumerate() {
            let mut top = ChartBuilder::on(&cols[j])
                .caption(format!("{} ({})", day.label, &rows[0].time[..10]), ("sans-serif", 17))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(50)
                .build_cartesian_2d(0f64..23f64, 0f64..power_max)
                .map_err(draw_err)?;
            top.configure_mesh()
                .x_desc("hour (UTC)")
                .y_desc("MW")
                .x_label_formatter(&|x| format!("{x:.0}"))
                .light_line_style(LIGHT)
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(draw_err)?;
            let line = |f: fn(&TraceRow) -> f64| rows.iter().enumerate().map(move |(h, r)| (h as f64, f(r))).collect::<Vec<_>>();
            for (k, (name, f)) in [("load", (|r: &TraceRow| r.load_mw) as fn(&TraceRow) -> f64), ("PV", |r| r.pv_mw), ("WT", |r| r.wt_mw)].into_iter().enumerate() {
                let c = [BLACK, RGBColor(230, 160, 0), RGBColor(31, 119, 180)][k];
                let s = top.draw_series(LineSeries::new(line(f), c.stroke_width(2))).map_err(draw_err)?;
                if j == 0 {
                    s.label(name).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3)));
                }
            }
            if j == 0 {
                legend!(top, SeriesLabelPosition::UpperLeft, 13);
            }
            let mut bottom = ChartBuilder::on(&cols[n + j])
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(50)
                .right_y_label_area_size(45)
                .build_cartesian_2d(0f64..23f64, (pmin - pad)..(pmax + pad))
                .map_err(draw_err)?
                .set_secondary_coord(0f64..23f64, self.soe_range.0..self.soe_range.1);
            bottom
                .configure_mesh()
                .x_desc("hour (UTC)")
                .y_desc("price (£/MWh)")
                .x_label_formatter(&|x| format!("{x:.0}"))
                .y_label_formatter(&|y| format!("{y:.0}"))
                .light_line_style(LIGHT)
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(draw_err)?;
            bottom.configure_secondary_axes().y_desc("SoE").label_style(("sans-serif", 13)).draw().map_err(draw_err)?;
            let s = bottom.draw_series(LineSeries::new(line(|r| r.price), BLACK.stroke_width(3))).map_err(draw_err)?;
            if j == 0 {
                s.label("price").legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(3)));
            }
            for (k, name) in self.ess.iter().enumerate() {
                let c = Palette99::pick(k + 1).to_rgba();
                let pts: Vec<(f64, f64)> = rows.iter().enumerate().map(|(h, r)| (h as f64, r.soe[k])).collect();
                let s = bottom.draw_secondary_series(LineSeries::new(pts, c.stroke_width(2))).map_err(draw_err)?;
                if j == 0 {
                    s.label(format!("SoE {name}")).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3)));
                }
            }
            if j == 0 {
                legend!(bottom, SeriesLabelPosition::UpperLeft, 12);
            }
        }
        Ok(())
    }
}

/// Fig. 6: box plots of the high-risk buses' voltages over the test period, per algorithm.
struct Voltages<'a> {
    title: String,
    buses: Vec<usize>,
    series: Vec<(&'a str, &'a [TraceRow])>,
    limits: (f64, f64),
}

impl Figure for Voltages<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let nb = self.buses.len();
        let (lo, hi) = (self.limits.0 - 0.01, self.limits.1 + 0.01);
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d((0..nb.saturating_sub(1)).into_segmented(), lo as f32..hi as f32)
            .map_err(draw_err)?;
        let buses = self.buses.clone();
        chart
            .configure_mesh()
            .x_desc("high-risk bus")
            .y_desc("|V| (p.u.)")
            .x_labels(nb)
            .x_label_formatter(&move |v| match v {
                SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => buses.get(*i).map(|b| b.to_string()).unwrap_or_default(),
                SegmentValue::Last => String::new(),
            })
            .light_line_style(LIGHT)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(draw_err)?;
        for (y, name) in [(self.limits.0, "V_min"), (self.limits.1, "V_max")] {
            chart
                .draw_series(std::iter::once(PathElement::new(vec![(SegmentValue::Exact(0), y as f32), (SegmentValue::Last, y as f32)], RED.stroke_width(2))))
                .map_err(draw_err)?
                .label(format!("{name} = {y:.2} p.u."))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RED.stroke_width(2)));
        }
        let g = self.series.len() as f64;
        let width = 60.0 / g.max(1.0);
        for (k, (name, trace)) in self.series.iter().enumerate() {
            let c = color(k);
            let boxes: Vec<_> = (0..nb)
                .map(|i| {
                    let v: Vec<f64> = trace.iter().map(|r| r.vm_risk[i]).collect();
                    Boxplot::new_vertical(SegmentValue::CenterOf(i), &Quartiles::new(&v))
                        .width(width as u32)
                        .whisker_width(0.6)
                        .style(c.stroke_width(1))
                        .offset((k as f64 - (g - 1.0) / 2.0) * (width + 2.0))
                })
                .collect();
            chart.draw_series(boxes).map_err(draw_err)?.label(*name).legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], c.filled()));
        }
        legend!(chart, SeriesLabelPosition::UpperRight, 14);
        Ok(())
    }
}

/// Draws every figure the data allow into `out`; returns notes on what each shows (the days picked).
pub fn draw_all(
    sc: &Scenario,
    out: &Path,
    rewards: &[(String, Vec<Vec<EpisodeMetrics>>)],
    unsafe_per_episode: &[(String, Vec<Vec<f64>>)],
    traces: &[(String, Vec<TraceRow>)],
    dispatch: Option<&(String, Vec<TraceRow>)>,
) -> Result<Vec<String>> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| anyhow!("the figure font in study/assets is not a font"))?;
    let mut notes = Vec::new();
    if !rewards.is_empty() {
        let series = rewards.iter().map(|(n, runs)| (n.clone(), runs.iter().map(|r| r.iter().map(|m| m.reward).collect()).collect())).collect();
        let title = format!("{}: training reward per episode (eq. 14)", sc.name);
        render(&Curves { title, y_label: "episode reward", series, band: true, zoom: true, legend_at: SeriesLabelPosition::LowerRight }, out, "fig4_reward", (1500, 600))?;
        notes.push("fig4_reward: eq. 14 summed over each 480-hour training episode, mean ± sample std over seeds".into());
        let series = unsafe_per_episode.to_vec();
        let title = format!("{}: unsafe proposals per training episode", sc.name);
        render(
            &Curves { title, y_label: "proposals breaking a voltage limit", series, band: false, zoom: false, legend_at: SeriesLabelPosition::UpperRight },
            out,
            "fig7_unsafe_training",
            (1000, 600),
        )?;
        notes.push("fig7_unsafe_training: per episode, proposals judged unsafe by the guard (ACPF-SAC, SA2CO: then replaced) or, unguarded, executed commands that broke a limit (SAC, CSAC); mean over seeds".into());
    }
    if let Some((name, trace)) = dispatch {
        let days = pick_days(trace);
        let stem = if sc.ess.len() > 4 { "fig9_dispatch_days" } else { "fig5_dispatch_days" };
        let (lo, hi) = sc.ess.iter().fold((1.0f64, 0.0f64), |(a, b), e| (a.min(e.soe_min), b.max(e.soe_max)));
        let fig = Days {
            title: format!("{}: {name} on four test days", sc.name),
            trace,
            days: &days,
            ess: sc.ess.iter().map(|e| e.name.clone()).collect(),
            soe_range: (lo - 0.05, hi + 0.05),
        };
        render(&fig, out, stem, (1600, 900))?;
        notes.extend(days.iter().map(|d| format!("{stem} {}: {}", d.label, d.why)));
    }
    let boxed: Vec<(&str, &[TraceRow])> = traces.iter().filter(|(n, _)| n != "Optimization").map(|(n, t)| (n.as_str(), t.as_slice())).collect();
    if !boxed.is_empty() {
        let risk = sa2co_guard::risk::high_risk_buses(sc)?;
        let buses = risk.iter().map(|&i| sc.network.buses[i].id).collect();
        let title = format!("{}: voltages of the {} high-risk buses over the test period", sc.name, risk.len());
        render(&Voltages { title, buses, series: boxed, limits: (sc.limits.vmin_pu, sc.limits.vmax_pu) }, out, "fig6_voltages", (1400, 650))?;
        notes.push("fig6_voltages: box = quartiles, whiskers = 1.5 IQR, of each hour's |V| over the test period (seed 0 of each algorithm)".into());
    }
    Ok(notes)
}
