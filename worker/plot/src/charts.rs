//! The report's charts (`coordinator report`): the paper's Figs. 2, 4/5 and the Θ matrix,
//! drawn from numbers the caller read from its store. Every chart uses the one embedded
//! font ([`crate::FONT`], registered by [`crate::register_font`]).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::{Frame, FONT};

/// What drawing a chart gives: nothing, or why it failed.
pub type Drawn = std::result::Result<(), Box<dyn std::error::Error>>;

/// One evaluation of a job's trace: its objective value and the search that asked for it
/// (`screen`, `powell`, `polish 1`, `lbfgsb 0`, ...: one colour each).
#[derive(Debug, Clone, PartialEq)]
pub struct TracePoint {
    /// The objective `L / L(X0)`; non-finite or non-positive values are not drawn.
    pub value: f64,
    /// The phase or search it belongs to.
    pub search: String,
}

/// Size of [`job_figure`], pixels.
pub const JOB_FIGURE_SIZE: (u32, u32) = (1800, 700);
/// At most this many searches get a colour and a legend entry of their own; the rest share
/// grey ("other searches").
pub const MAX_SEARCHES: usize = 7;
/// Decades the objective's axis spans at most above its lowest value: what lies higher is
/// clipped at the frame.
pub const TRACE_DECADES: i32 = 12;

/// Okabe and Ito's colour-blind-safe palette (without its yellow, faint on white).
const SEARCH_COLOURS: [RGBColor; MAX_SEARCHES] = [
    RGBColor(0, 114, 178),
    RGBColor(230, 159, 0),
    RGBColor(0, 158, 115),
    RGBColor(213, 94, 0),
    RGBColor(86, 180, 233),
    RGBColor(204, 121, 167),
    RGBColor(120, 80, 40),
];
const OTHER: RGBColor = RGBColor(150, 150, 150);

/// What panel B's objective is, which decides its axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TraceScale {
    /// A ratio `delta = L / L(X0)`, positive: a log axis (the frame's `y` in `log10`).
    Ratio,
    /// A filter's `F`, already in decades and negative when the stop bands are suppressed:
    /// a linear axis labelled `F` (a log axis would drop every negative value).
    Filter,
}

/// Figs. 4/5 of the paper for one job, [`JOB_FIGURE_SIZE`]: (A) the relative density of each
/// of the `cells` cell layers along z with the crystal (`crystal`, a range of cell layers)
/// shaded and the cells outside it at 1, `range` the allowed densities; (B) the objective
/// over the evaluations in stored order (`trace`) on the axis `scale` chooses (log for a ratio, linear for a filter's `F`), one colour per search, the
/// best so far as a black line, clipped to its frame. `densities` are the crystal's (none:
/// homogeneous). Returns panel B's frame (`y` in `log10` of a ratio, in `F` itself for a filter).
#[allow(clippy::too_many_arguments)]
pub fn job_figure(
    path: &Path,
    id: &str,
    cells: u32,
    crystal: std::ops::Range<u32>,
    range: [f64; 2],
    densities: Option<&[f64]>,
    trace: &[TracePoint],
    scale: TraceScale,
) -> Result<Frame, Box<dyn std::error::Error>> {
    let root = BitMapBackend::new(path, JOB_FIGURE_SIZE).into_drawing_area();
    let frame = draw_job(&root, id, cells, crystal, range, densities, trace, scale)?;
    root.present()?;
    Ok(frame)
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn draw_job<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    id: &str,
    cells: u32,
    crystal: std::ops::Range<u32>,
    range: [f64; 2],
    densities: Option<&[f64]>,
    trace: &[TracePoint],
    scale: TraceScale,
) -> Result<Frame, Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (a, b) = root.split_horizontally(JOB_FIGURE_SIZE.0 * 4 / 9);
    let n = f64::from(cells);
    let y_top = range[1].max(1.0) * 1.1;
    let mut chart = ChartBuilder::on(&a)
        .caption(format!("(A) {id}: relative densities"), (FONT, 28))
        .margin(15)
        .margin_right(25)
        .x_label_area_size(60)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..n, 0.0..y_top)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("cell layer along z (count from the actuator)")
        .y_desc("relative density  d = ρ / ρ₀")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.1}"))
        .label_style((FONT, 20))
        .axis_desc_style((FONT, 22))
        .draw()?;
    let c0 = f64::from(crystal.start);
    let c1 = f64::from(crystal.end);
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(c0, 0.0), (c1, y_top)],
            RGBColor(255, 236, 200).filled(),
        )))?
        .label("crystal")
        .legend(|(x, y)| {
            Rectangle::new(
                [(x, y - 8), (x + 30, y + 8)],
                RGBColor(255, 236, 200).filled(),
            )
        });
    let mut profile = Vec::new();
    for layer in 0..cells {
        let i = f64::from(layer);
        let d = if i >= c0 && i < c1 {
            densities
                .and_then(|ds| ds.get((i - c0) as usize).copied())
                .unwrap_or(1.0)
        } else {
            1.0
        };
        profile.push(Rectangle::new(
            [(i + 0.1, 0.0), (i + 0.9, d.clamp(0.0, y_top))],
            SEARCH_COLOURS[0].filled(),
        ));
    }
    chart.draw_series(profile)?;
    let bounds = range.map(|r| vec![(0.0, r), (n, r)]);
    for (k, line) in bounds.into_iter().enumerate() {
        let s = chart.draw_series(LineSeries::new(line, BLACK.stroke_width(1)))?;
        if k == 0 {
            s.label(format!("allowed range [{}, {}]", range[0], range[1]))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], BLACK));
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 18))
        .draw()?;

    objective_panel(&b, id, trace, scale)
}

impl TraceScale {
    /// Where value `v` is drawn on the axis: `log10 v` for a ratio (none unless finite and
    /// positive), `v` for `F` (none unless finite).
    fn y(self, v: f64) -> Option<f64> {
        match self {
            TraceScale::Ratio => (v.is_finite() && v > 0.0).then(|| v.log10()),
            TraceScale::Filter => v.is_finite().then_some(v),
        }
    }
}

/// The objective's axis, in [`TraceScale::y`]'s units. A ratio: decades from the lowest
/// positive value to the highest, at most [`TRACE_DECADES`], at least two. `F`: its lowest
/// to its highest value, at most [`TRACE_DECADES`] above the lowest (a pass band far under
/// its floor costs hundreds), at least 0.2. Both padded by a twentieth.
fn trace_range(trace: &[TracePoint], scale: TraceScale) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for y in trace.iter().filter_map(|p| scale.y(p.value)) {
        lo = lo.min(y);
        hi = hi.max(y);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let (lo, hi) = match scale {
        TraceScale::Ratio => {
            let lo = lo.floor();
            (
                lo,
                hi.ceil().min(lo + f64::from(TRACE_DECADES)).max(lo + 2.0),
            )
        }
        TraceScale::Filter => (lo, hi.min(lo + f64::from(TRACE_DECADES)).max(lo + 0.2)),
    };
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// A log axis's tick label: `10^e` on whole decades, nothing between them.
fn decade_tick(e: &f64) -> String {
    if (e - e.round()).abs() < 1e-9 {
        crate::decade_label(e.round() as i32)
    } else {
        String::new()
    }
}

/// How an axis writes its ticks.
type TickLabel = dyn Fn(&f64) -> String;

fn objective_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    id: &str,
    trace: &[TracePoint],
    scale: TraceScale,
) -> Result<Frame, Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let nv = (trace.len().max(2) - 1) as f64;
    let (y0, y1) = trace_range(trace, scale);
    let (x0, x1) = (-0.02 * nv, nv * 1.02);
    let mut chart = ChartBuilder::on(area)
        .caption(format!("(B) {id}: objective"), (FONT, 28))
        .margin(15)
        .margin_right(25)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let int_x = |v: &f64| {
        if (v - v.round()).abs() < 1e-9 {
            format!("{}", v.round() as i64)
        } else {
            String::new()
        }
    };
    let (d0, d1) = (y0.ceil() as i32, y1.floor() as i32);
    let linear = |v: &f64| format!("{v:.2}");
    let (y_desc, y_labels, y_format): (&str, usize, &TickLabel) = match scale {
        TraceScale::Ratio => (
            "objective  L / L(X0)  (log scale)",
            (d1 - d0 + 1).max(2) as usize,
            &decade_tick,
        ),
        TraceScale::Filter => ("F  (mean log₁₀ Θ of the stop bands + penalty)", 8, &linear),
    };
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .bold_line_style(RGBColor(230, 230, 230))
        .x_desc("evaluation (count, in stored order)")
        .y_desc(y_desc)
        .x_label_formatter(&int_x)
        .y_labels(y_labels)
        .y_label_formatter(y_format)
        .label_style((FONT, 20))
        .axis_desc_style((FONT, 22))
        .draw()?;

    // Searches in order of first appearance, each its colour.
    let mut names: Vec<&str> = Vec::new();
    for p in trace {
        if !names.contains(&p.search.as_str()) {
            names.push(&p.search);
        }
    }
    let colour = |name: &str| {
        names
            .iter()
            .position(|n| *n == name)
            .filter(|&i| i < MAX_SEARCHES)
            .map_or(OTHER, |i| SEARCH_COLOURS[i])
    };
    let inside = |(x, y): (f64, f64)| x >= x0 && x <= x1 && y >= y0 && y <= y1;
    // The best so far: a step line through the running minimum (on the axis, which is
    // monotone in the value).
    let mut best = f64::INFINITY;
    let mut steps: Vec<(f64, f64)> = Vec::new();
    for (i, y) in trace
        .iter()
        .enumerate()
        .filter_map(|(i, p)| Some((i, scale.y(p.value)?)))
    {
        if y < best {
            if best.is_finite() {
                steps.push((i as f64, best));
            }
            best = y;
            steps.push((i as f64, best));
        }
    }
    if best.is_finite() {
        steps.push((nv, best));
    }
    let mut first = true;
    for piece in crate::frame::clip_polyline(&steps, (x0, x1), (y0, y1)) {
        let s = chart.draw_series(LineSeries::new(piece, BLACK.stroke_width(2)))?;
        if std::mem::take(&mut first) {
            s.label("best so far").legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 30, y)], BLACK.stroke_width(2))
            });
        }
    }
    for (k, name) in names.iter().enumerate().take(MAX_SEARCHES + 1) {
        let pts: Vec<(f64, f64)> = trace
            .iter()
            .enumerate()
            .filter(|(_, p)| {
                if k < MAX_SEARCHES {
                    p.search == *name
                } else {
                    colour(&p.search) == OTHER
                }
            })
            .filter_map(|(i, p)| Some((i as f64, scale.y(p.value)?)))
            .filter(|&q| inside(q))
            .collect();
        let c = if k < MAX_SEARCHES {
            colour(name)
        } else {
            OTHER
        };
        let label = if k < MAX_SEARCHES {
            (*name).to_owned()
        } else {
            "other searches".to_owned()
        };
        chart
            .draw_series(pts.into_iter().map(|q| Circle::new(q, 4, c.filled())))?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 15, y), 5, c.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 18))
        .draw()?;
    chart
        .plotting_area()
        .draw(&Rectangle::new([(x0, y0), (x1, y1)], BLACK.stroke_width(1)))?;
    Ok(Frame::of(&chart))
}

/// Width of [`theta_figure`], pixels; its height is `140 + 90` per row.
pub const THETA_WIDTH: u32 = 1400;
/// Width of its colour bar, labels included.
const THETA_BAR_W: u32 = 280;

/// The matrix `Theta_ik = L(X_f^i, Gamma_k) / L(X0, Gamma_k)` of one group of jobs: a row per
/// job (`rows`: its name and its five values), coloured by `log10 Theta` on viridis with a
/// colour bar in decades (grey when not measured), each cell's value written in it.
pub fn theta_figure(path: &Path, group: &str, rows: &[(String, [f64; 5])]) -> Drawn {
    let h = 140 + 90 * rows.len() as u32;
    let root = BitMapBackend::new(path, (THETA_WIDTH, h)).into_drawing_area();
    draw_theta(&root, group, rows)?;
    root.present()?;
    Ok(())
}

/// The decades of the Θ colour scale: floor and ceiling of `log10 Theta` over the finite
/// positive values, at least one apart, `(-1, 0)` when none.
fn theta_decades(rows: &[(String, [f64; 5])]) -> (i32, i32) {
    decades_of(rows.iter().flat_map(|r| r.1.iter().copied()))
}

/// Floor and ceiling of `log10 v` over the finite positive `values`, at least one apart,
/// `(-1, 0)` when none: the Θ scales' decades.
fn decades_of(values: impl Iterator<Item = f64>) -> (i32, i32) {
    let logs = values.filter(|v| v.is_finite() && *v > 0.0).map(f64::log10);
    let (lo, hi) = logs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), l| {
        (a.min(l), b.max(l))
    });
    if !lo.is_finite() {
        return (-1, 0);
    }
    let (lo, hi) = (lo.floor() as i32, hi.ceil() as i32);
    (lo, hi.max(lo + 1))
}

fn draw_theta<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    group: &str,
    rows: &[(String, [f64; 5])],
) -> Drawn
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (w, _) = root.dim_in_pixel();
    let (left, bar) = root.split_horizontally(w - THETA_BAR_W);
    let mut chart = ChartBuilder::on(&left)
        .caption(format!("Θ = L(X_f^i, Γk) / L(X0, Γk), {group}"), (FONT, 26))
        .margin(15)
        .x_label_area_size(60)
        .y_label_area_size(330)
        .build_cartesian_2d(-0.5..4.5, -0.5..(rows.len() as f64 - 0.5))?;
    let names: Vec<String> = rows.iter().map(|r| r.0.clone()).collect();
    let nr = rows.len();
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(5)
        .y_labels(nr)
        .x_desc("band Γk: Ω ∈ [0, 2), μ/π ∈ [0.2(k−1), 0.2k)")
        .x_label_formatter(&|v: &f64| format!("Γ{}", v.round() as i64 + 1))
        .y_label_formatter(&|v: &f64| {
            let i = nr.saturating_sub(1 + v.round().max(0.0) as usize);
            names.get(i).cloned().unwrap_or_default()
        })
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()?;
    let (low, high) = theta_decades(rows);
    let span = f64::from(high - low);
    for (r, (_, t)) in rows.iter().enumerate() {
        let y = (nr - 1 - r) as f64;
        for (k, &v) in t.iter().enumerate() {
            let x = k as f64;
            let rgb = if v.is_finite() && v > 0.0 {
                crate::colormap::viridis((v.log10() - f64::from(low)) / span)
            } else {
                [200, 200, 200]
            };
            let [cr, cg, cb] = rgb;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                RGBColor(cr, cg, cb).filled(),
            )))?;
            let ink = if crate::colormap::is_dark(rgb) {
                WHITE
            } else {
                BLACK
            };
            chart.draw_series(std::iter::once(Text::new(
                if v.is_finite() {
                    format!("{v:.3}")
                } else {
                    "–".into()
                },
                (x - 0.15, y + 0.05),
                (FONT, 20).into_font().color(&ink),
            )))?;
        }
    }
    crate::colour_bar(&bar, (low, high), (55, 60), (18, 20), "Θ (log scale)")?;
    Ok(())
}

/// What a filter asks of a band, for [`theta_bars`]' colours.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Goal {
    /// Suppress it: a red bar.
    Stop,
    /// Keep `Theta` at or above the floor: a blue bar with the floor drawn across it.
    Pass,
}

/// One bar of [`theta_bars`].
#[derive(Debug, Clone, PartialEq)]
pub struct ThetaBar {
    /// Its label under the axis (the band, short).
    pub label: String,
    /// Stop or pass.
    pub goal: Goal,
    /// `Theta = L(X, b) / L(X0, b)`; not drawn unless finite and positive.
    pub theta: f64,
}

/// Size of [`theta_bars`], pixels.
pub const THETA_BARS_SIZE: (u32, u32) = (1200, 750);
/// The bars' colours: stop red, pass blue (Okabe and Ito's vermilion and blue).
pub const STOP_BAR: RGBColor = RGBColor(213, 94, 0);
/// See [`STOP_BAR`].
pub const PASS_BAR: RGBColor = RGBColor(0, 114, 178);
/// The floor's line over a pass bar.
pub const FLOOR_LINE: RGBColor = RGBColor(0, 0, 0);

/// A filter's Θ at one point, [`THETA_BARS_SIZE`]: one bar per band (`bars`, stop bands then
/// pass bands) on a log axis from the bottom of the frame to `log10 Theta`, coloured by
/// goal, its value written above it; `floor` (`pass_at_least`) drawn as a black line across
/// each pass bar; the homogeneous level `Theta = 1` a grey dashed line across the chart.
/// The axis spans every Θ, the floor and 1 ([`decades_of`], Θ's scale) and half a decade
/// more, the legend's room at the upper left (over the stop bars, low by design). Returns the frame
/// (`y` in `log10 Theta`).
pub fn theta_bars(
    path: &Path,
    title: &str,
    bars: &[ThetaBar],
    floor: f64,
) -> Result<Frame, Box<dyn std::error::Error>> {
    let root = BitMapBackend::new(path, THETA_BARS_SIZE).into_drawing_area();
    let frame = draw_theta_bars(&root, title, bars, floor)?;
    root.present()?;
    Ok(frame)
}

fn draw_theta_bars<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    bars: &[ThetaBar],
    floor: f64,
) -> Result<Frame, Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (low, high) = decades_of(bars.iter().map(|b| b.theta).chain([1.0, floor]));
    // Half a decade above the top decade: room for the values over the bars, the level 1
    // off the frame, and the legend.
    let (y0, y1) = (f64::from(low), f64::from(high) + 0.5);
    let n = bars.len().max(1);
    let (x0, x1) = (-0.5, n as f64 - 0.5);
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 28))
        .margin(20)
        .margin_right(30)
        .x_label_area_size(70)
        .y_label_area_size(100)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let labels: Vec<String> = bars.iter().map(|b| b.label.clone()).collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .light_line_style(WHITE)
        .bold_line_style(RGBColor(230, 230, 230))
        .x_labels(n)
        .x_label_formatter(&|v: &f64| {
            let i = v.round();
            if (v - i).abs() < 1e-9 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_labels((high - low + 1).max(2) as usize)
        .y_label_formatter(&decade_tick)
        .y_desc("Θ = L(X, b) / L(X0, b)  (log scale)")
        .label_style((FONT, 20))
        .axis_desc_style((FONT, 22))
        .draw()?;
    let top = |t: f64| (t.is_finite() && t > 0.0).then(|| t.log10().clamp(y0, y1));
    let mut legend = [false; 2];
    for (i, b) in bars.iter().enumerate() {
        let x = i as f64;
        let Some(y) = top(b.theta) else { continue };
        let (c, k, name) = match b.goal {
            Goal::Stop => (STOP_BAR, 0, "stop band"),
            Goal::Pass => (PASS_BAR, 1, "pass band"),
        };
        let s = chart.draw_series(std::iter::once(Rectangle::new(
            [(x - 0.3, y0), (x + 0.3, y)],
            c.filled(),
        )))?;
        if !std::mem::replace(&mut legend[k], true) {
            s.label(name)
                .legend(move |(x, y)| Rectangle::new([(x, y - 8), (x + 30, y + 8)], c.filled()));
        }
        chart.draw_series(std::iter::once(Text::new(
            format!("{:.3}", b.theta),
            (x - 0.12, (y + 0.04 * (y1 - y0)).min(y1)),
            (FONT, 20).into_font().color(&BLACK),
        )))?;
    }
    let mut first = true;
    if let Some(f) = top(floor) {
        for (i, _) in bars
            .iter()
            .enumerate()
            .filter(|(_, b)| b.goal == Goal::Pass)
        {
            let x = i as f64;
            let s = chart.draw_series(std::iter::once(PathElement::new(
                vec![(x - 0.42, f), (x + 0.42, f)],
                FLOOR_LINE.stroke_width(4),
            )))?;
            if std::mem::take(&mut first) {
                s.label(format!("floor Θ = {floor}")).legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 30, y)], FLOOR_LINE.stroke_width(4))
                });
            }
        }
    }
    let grey = RGBColor(110, 110, 110);
    let (pw, _) = chart.plotting_area().dim_in_pixel();
    let one: Vec<_> = crate::dashes(
        (x0, 0.0),
        (x1, 0.0),
        ((x1 - x0) / f64::from(pw.max(1)), 1.0),
    )
    .into_iter()
    .map(|d| PathElement::new(d, grey.stroke_width(2)))
    .collect();
    chart
        .draw_series(one)?
        .label("homogeneous column, Θ = 1")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], grey.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 18))
        .draw()?;
    chart
        .plotting_area()
        .draw(&Rectangle::new([(x0, y0), (x1, y1)], BLACK.stroke_width(1)))?;
    Ok(Frame::of(&chart))
}

/// A line chart, 1000 x 700: `lines` (a legend name and its points each), `points` as
/// measured circles; the axes fit everything finite. Fails when nothing is finite.
pub fn lines_figure(
    path: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    lines: &[(String, Vec<(f64, f64)>)],
    points: &[(f64, f64)],
) -> Drawn {
    let all = lines.iter().flat_map(|l| l.1.iter()).chain(points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in all {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if !x0.is_finite() {
        return Err("nothing to draw".into());
    }
    let pad = |a: f64, b: f64| {
        let d = (b - a).abs().max(1e-3) * 0.08;
        (a - d)..(b + d)
    };
    let root = BitMapBackend::new(path, (1000, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 28))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(75)
        .build_cartesian_2d(pad(x0, x1), pad(y0, y1))?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .label_style((FONT, 18))
        .axis_desc_style((FONT, 20))
        .draw()?;
    let colours = [BLACK, RED, BLUE, GREEN, MAGENTA, CYAN];
    for (i, (name, pts)) in lines.iter().enumerate() {
        let c = colours[i % colours.len()];
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], c.stroke_width(2)));
    }
    if !points.is_empty() {
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 6, BLUE.filled())))?
            .label("measured")
            .legend(|(x, y)| Circle::new((x + 15, y), 6, BLUE.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((FONT, 18))
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png_size(path: &Path) -> (u32, u32) {
        let bytes = std::fs::read(path).expect("read");
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        (be(&bytes[16..20]), be(&bytes[20..24]))
    }

    fn pixel(buf: &[u8], w: u32, x: i32, y: i32) -> [u8; 3] {
        let i = 3 * (y as usize * w as usize + x as usize);
        [buf[i], buf[i + 1], buf[i + 2]]
    }

    fn trace(values: &[f64]) -> Vec<TracePoint> {
        values
            .iter()
            .enumerate()
            .map(|(i, &value)| TracePoint {
                value,
                search: if i < 4 {
                    "screen".into()
                } else {
                    format!("polish {}", i % 2)
                },
            })
            .collect()
    }

    #[test]
    fn the_objective_stays_inside_its_frame() {
        assert!(crate::register_font());
        // Values far outside any sensible axis: 1e40 above, NaN, infinities and negatives
        // that a log axis cannot show.
        let values = [
            1.0,
            1e40,
            0.5,
            f64::NAN,
            0.2,
            f64::INFINITY,
            -3.0,
            1e38,
            0.01,
            f64::NEG_INFINITY,
            1e40,
            0.004,
        ];
        let (w, h) = JOB_FIGURE_SIZE;
        let mut buf = vec![0u8; (w * h * 3) as usize];
        let frame = {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            let f = draw_job(
                &root,
                "clip",
                10,
                2..6,
                [0.4, 1.6],
                Some(&[0.4, 1.6, 1.0, 0.7]),
                &trace(&values),
                TraceScale::Ratio,
            )
            .expect("draw");
            root.present().expect("present");
            f
        };
        // The axis starts at the lowest value's decade and spans at most TRACE_DECADES.
        assert!(
            frame.y.0 < 0.004f64.log10() && frame.y.0 > -4.0,
            "{:?}",
            frame.y
        );
        assert!(frame.y.1 <= -3.0 + f64::from(TRACE_DECADES) + 1.0);
        let (px, py) = frame.pixels.clone();
        // The gap above the frame (under the caption) and right of it: background only.
        // The frame line itself is 1 px on the area's edge; start 2 px out.
        for x in px.start..px.end {
            for y in (py.start - 6)..(py.start - 1) {
                assert_eq!(
                    pixel(&buf, w, x, y),
                    [255, 255, 255],
                    "drawn above at ({x}, {y})"
                );
            }
        }
        for x in (px.end + 1)..(w as i32) {
            for y in py.start..py.end {
                assert_eq!(
                    pixel(&buf, w, x, y),
                    [255, 255, 255],
                    "drawn right at ({x}, {y})"
                );
            }
        }
        // The best so far is drawn: black at the last evaluation's best.
        let (bx, by) = frame.to_pixel(10.0, 0.01f64.log10());
        let black = (-2..=2).any(|d| pixel(&buf, w, bx, by + d) == [0, 0, 0]);
        assert!(black, "no best-so-far line at ({bx}, {by})");
        // A screen point, in the first search colour.
        let (sx, sy) = frame.to_pixel(2.0, 0.5f64.log10());
        assert_eq!(pixel(&buf, w, sx, sy), [0, 114, 178]);
    }

    /// A filter's F on a linear axis: negative values are drawn where they are (a log axis
    /// would drop them), the best so far is the lowest F.
    #[test]
    fn a_filter_objective_is_drawn_on_a_linear_axis() {
        assert!(crate::register_font());
        let values = [0.0, -0.4, 2.5, f64::NAN, -1.3, -0.9, f64::INFINITY, -2.1];
        let (w, h) = JOB_FIGURE_SIZE;
        let mut buf = vec![0u8; (w * h * 3) as usize];
        let frame = {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            let f = draw_job(
                &root,
                "f",
                10,
                2..6,
                [0.4, 1.6],
                None,
                &trace(&values),
                TraceScale::Filter,
            )
            .expect("draw");
            root.present().expect("present");
            f
        };
        // The axis spans the values themselves: -2.1 to 2.5, padded.
        assert!(frame.y.0 < -2.1 && frame.y.0 > -2.5, "{:?}", frame.y);
        assert!(frame.y.1 > 2.5 && frame.y.1 < 3.0, "{:?}", frame.y);
        // A screen point at F = -0.4 in the first search colour; a polish one at -1.3.
        let (sx, sy) = frame.to_pixel(1.0, -0.4);
        assert_eq!(pixel(&buf, w, sx, sy), [0, 114, 178]);
        let (px, py) = frame.to_pixel(4.0, -1.3);
        assert_eq!(pixel(&buf, w, px, py), [230, 159, 0]);
        // The best so far: -1.3 from evaluation 4 until the lowest F, -2.1, at 7.
        let (bx, by) = frame.to_pixel(6.0, -1.3);
        let black = (-2..=2).any(|d| pixel(&buf, w, bx, by + d) == [0, 0, 0]);
        assert!(black, "no best-so-far line at ({bx}, {by})");
        let (bx, by) = frame.to_pixel(7.0, -1.8);
        let black = (-2..=2).any(|d| pixel(&buf, w, bx + d, by) == [0, 0, 0]);
        assert!(black, "no step down to the lowest F at ({bx}, {by})");
        // A ratio trace keeps its log axis.
        assert_eq!(
            trace_range(&trace(&[1.0, 0.01]), TraceScale::Ratio),
            (-2.1, 0.1)
        );
    }

    /// Θ bars: a stop bar red to its Θ, a pass bar blue, the floor a black line across the
    /// pass bar only, the homogeneous level 1 on the axis.
    #[test]
    fn theta_bars_show_goal_floor_and_homogeneous_level() {
        assert!(crate::register_font());
        let bars = [
            ThetaBar {
                label: "stop Γ4".into(),
                goal: Goal::Stop,
                theta: 0.02,
            },
            ThetaBar {
                label: "pass Γ1".into(),
                goal: Goal::Pass,
                theta: 0.8,
            },
            ThetaBar {
                label: "pass Γ2".into(),
                goal: Goal::Pass,
                theta: 0.1,
            },
        ];
        let (w, h) = THETA_BARS_SIZE;
        if let Some(dir) = std::env::var_os("PLOT_TEST_OUT") {
            theta_bars(&Path::new(&dir).join("bars.png"), "t", &bars, 0.5).expect("png");
        }
        let mut buf = vec![0u8; (w * h * 3) as usize];
        let frame = {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            let f = draw_theta_bars(&root, "t", &bars, 0.5).expect("draw");
            root.present().expect("present");
            f
        };
        // The axis: 10^-2 .. 10^0 (Θ, the floor and 1).
        assert_eq!(frame.y, (-2.0, 0.5));
        let at = |x: f64, y: f64| {
            let (px, py) = frame.to_pixel(x, y);
            pixel(&buf, w, px, py)
        };
        let c = |r: RGBColor| [r.0, r.1, r.2];
        // Inside each bar, below its top: its goal's colour; above the top: not.
        assert_eq!(at(0.1, -1.9), c(STOP_BAR));
        assert_eq!(at(1.1, -0.5), c(PASS_BAR));
        assert_eq!(at(2.1, -1.5), c(PASS_BAR));
        assert_ne!(at(2.1, -0.6), c(PASS_BAR));
        assert_ne!(at(0.1, -1.5), c(STOP_BAR));
        // The floor: black across the pass bars (above the short one's top too), not over
        // the stop bar.
        let floor = 0.5f64.log10();
        assert_eq!(at(1.2, floor), c(FLOOR_LINE));
        assert_eq!(at(2.2, floor), c(FLOOR_LINE));
        assert_ne!(at(0.2, floor), c(FLOOR_LINE));
        // The homogeneous level: grey dashes along Θ = 1.
        let (_, y1) = frame.to_pixel(0.0, 0.0);
        let grey = (frame.pixels.0.start..frame.pixels.0.end)
            .filter(|&x| (-2..=2).any(|d| pixel(&buf, w, x, y1 + d) == [110, 110, 110]))
            .count();
        assert!(grey > 100, "{grey} grey pixels on Θ = 1");
    }

    #[test]
    fn every_chart_kind_draws_at_its_size() {
        assert!(crate::register_font());
        let keep = std::env::var_os("PLOT_TEST_OUT");
        let dir = keep.clone().map_or_else(
            || std::env::temp_dir().join(format!("plot-charts-{}", std::process::id())),
            std::path::PathBuf::from,
        );
        std::fs::create_dir_all(&dir).expect("dir");
        let job = dir.join("job.png");
        job_figure(
            &job,
            "j",
            12,
            3..7,
            [0.4, 1.6],
            None,
            &trace(&[1.0, 0.5, 0.7, 0.3, 0.2, 0.25, 0.1]),
            TraceScale::Ratio,
        )
        .expect("job");
        assert_eq!(png_size(&job), JOB_FIGURE_SIZE);
        // An empty trace still draws.
        job_figure(
            &job,
            "j",
            12,
            3..7,
            [0.4, 1.6],
            None,
            &[],
            TraceScale::Ratio,
        )
        .expect("empty job");

        let theta = dir.join("theta.png");
        let rows = vec![
            ("a (Γ1)".to_owned(), [0.05, 1.2, 0.9, 2.0, f64::NAN]),
            ("b (Γ4)".to_owned(), [1.1, 0.8, 0.3, 0.01, 1.0]),
        ];
        theta_figure(&theta, "P", &rows).expect("theta");
        let bars = dir.join("theta-bars.png");
        let one = [ThetaBar {
            label: "x".into(),
            goal: Goal::Pass,
            theta: f64::NAN,
        }];
        theta_bars(&bars, "t", &one, 0.5).expect("bars");
        assert_eq!(png_size(&bars), THETA_BARS_SIZE);
        theta_bars(&bars, "t", &[], 0.5).expect("no bars");
        assert_eq!(png_size(&theta), (THETA_WIDTH, 140 + 90 * 2));
        assert_eq!(theta_decades(&rows), (-2, 1));

        let lines = dir.join("lines.png");
        lines_figure(
            &lines,
            "t",
            "x (m)",
            "y (s)",
            &[("l".to_owned(), vec![(0.0, 1.0), (1.0, 2.0)])],
            &[(0.5, 1.5)],
        )
        .expect("lines");
        assert_eq!(png_size(&lines), (1000, 700));
        let clipped = dir.join("job-clipped.png");
        let far = [1.0, 1e40, 0.5, f64::NAN, 0.2, -3.0, 1e38, 0.01, 1e40, 0.004];
        job_figure(
            &clipped,
            "far",
            10,
            2..6,
            [0.4, 1.6],
            Some(&[0.4, 1.6, 1.0, 0.7]),
            &trace(&far),
            TraceScale::Ratio,
        )
        .expect("far");
        if keep.is_none() {
            std::fs::remove_dir_all(&dir).ok();
        }
    }

    #[test]
    fn the_theta_chart_has_a_colour_bar() {
        assert!(crate::register_font());
        let rows = vec![("a".to_owned(), [0.01, 0.1, 1.0, 10.0, 1.0])];
        let (w, h) = (THETA_WIDTH, 140 + 90);
        let mut buf = vec![0u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            draw_theta(&root, "g", &rows).expect("draw");
            root.present().expect("present");
        }
        // The bar's column, right of the matrix: its top is viridis' top, its bottom the
        // bottom (within the 2 px frame and a 120 px bar's steps).
        let x = (w - THETA_BAR_W + 40) as i32;
        let column: Vec<[u8; 3]> = (0..h as i32).map(|y| pixel(&buf, w, x, y)).collect();
        let has = |c: [u8; 3]| {
            column.iter().any(|p| {
                p.iter()
                    .zip(c)
                    .all(|(&a, b)| (i32::from(a) - i32::from(b)).abs() <= 16)
            })
        };
        assert!(
            has(crate::colormap::viridis(1.0)) && has(crate::colormap::viridis(0.0)),
            "{column:?}"
        );
    }
}
