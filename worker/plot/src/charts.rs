//! The report's charts (`coordinator report`): the paper's Figs. 2, 4/5 and the Θ matrix,
//! drawn from numbers the caller read from its store. Every chart uses the one embedded
//! font ([`crate::FONT`], registered by [`crate::register_font`]).

use std::path::Path;

use plotters::prelude::*;

use crate::FONT;

/// What drawing a chart gives: nothing, or why it failed.
pub type Drawn = std::result::Result<(), Box<dyn std::error::Error>>;

/// Figs. 4/5 of the paper for one job, 1600 x 600: (A) the relative density of each of the
/// `cells` cell layers along z with the crystal (`crystal`, a range of cell layers) shaded
/// and the cells outside it at 1, `range` the allowed densities; (B) the objective over the
/// evaluations (`values`, non-finite ones skipped). `densities` are the crystal's (none:
/// homogeneous).
pub fn job_figure(
    path: &Path,
    id: &str,
    cells: u32,
    crystal: std::ops::Range<u32>,
    range: [f64; 2],
    densities: Option<&[f64]>,
    values: &[f64],
) -> Drawn {
    let root = BitMapBackend::new(path, (1600, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let (a, b) = root.split_horizontally(800);
    let n = f64::from(cells);
    let mut chart = ChartBuilder::on(&a)
        .caption(format!("(A) {}: densities", id), (FONT, 28))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..n, 0.0..(range[1] * 1.1))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("cell layer along z")
        .y_desc("relative density d")
        .label_style((FONT, 18))
        .axis_desc_style((FONT, 20))
        .draw()?;
    let c0 = f64::from(crystal.start);
    let c1 = f64::from(crystal.end);
    chart.draw_series(std::iter::once(Rectangle::new(
        [(c0, 0.0), (c1, range[1] * 1.1)],
        RGBColor(255, 236, 200).filled(),
    )))?;
    let mut profile = Vec::new();
    for layer in 0..cells {
        let i = f64::from(layer);
        let d = if i >= c0 && i < c1 {
            densities.map_or(1.0, |ds| ds[(i - c0) as usize])
        } else {
            1.0
        };
        profile.push(Rectangle::new(
            [(i + 0.1, 0.0), (i + 0.9, d)],
            BLUE.mix(0.7).filled(),
        ));
    }
    chart.draw_series(profile)?;

    let nv = values.len().max(2) as f64;
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let top = finite.iter().copied().fold(1.0f64, f64::max) * 1.05;
    let mut chart = ChartBuilder::on(&b)
        .caption(format!("(B) {}: objective", id), (FONT, 28))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..nv, 0.0..top)?;
    chart
        .configure_mesh()
        .x_desc("evaluation")
        .y_desc("L / L(X0)")
        .label_style((FONT, 18))
        .axis_desc_style((FONT, 20))
        .draw()?;
    chart.draw_series(LineSeries::new(
        values
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(i, v)| (i as f64, *v)),
        RED.stroke_width(2),
    ))?;
    root.present()?;
    Ok(())
}

/// The matrix `Theta_ik = L(X_f^i, Gamma_k) / L(X0, Gamma_k)` of one group of jobs: a row per
/// job (`rows`: its name and its five values), coloured by `log10 Theta` on the diverging
/// map (blue below 1, red above; grey when not measured).
pub fn theta_figure(path: &Path, group: &str, rows: &[(String, [f64; 5])]) -> Drawn {
    let h = 140 + 90 * rows.len() as u32;
    let root = BitMapBackend::new(path, (1100, h)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("Θ = L(X_f^i, Γk) / L(X0, Γk), {group}"), (FONT, 26))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(330)
        .build_cartesian_2d(-0.5..4.5, -0.5..(rows.len() as f64 - 0.5))?;
    let names: Vec<String> = rows.iter().map(|r| r.0.clone()).collect();
    let nr = rows.len();
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(5)
        .y_labels(nr)
        .x_label_formatter(&|v: &f64| format!("Γ{}", v.round() as i64 + 1))
        .y_label_formatter(&|v: &f64| {
            let i = nr.saturating_sub(1 + v.round().max(0.0) as usize);
            names.get(i).cloned().unwrap_or_default()
        })
        .label_style((FONT, 16))
        .draw()?;
    for (r, (_, t)) in rows.iter().enumerate() {
        let y = (nr - 1 - r) as f64;
        for (k, &v) in t.iter().enumerate() {
            let x = k as f64;
            // log10 Theta over [-2, 2] onto the diverging map: blue below 1, red above.
            let s = if v > 0.0 {
                (0.5 + v.log10() / 4.0).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let [cr, cg, cb] = if v.is_finite() {
                crate::colormap::seismic(s)
            } else {
                [200, 200, 200]
            };
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                RGBColor(cr, cg, cb).filled(),
            )))?;
            chart.draw_series(std::iter::once(Text::new(
                if v.is_finite() {
                    format!("{v:.3}")
                } else {
                    "–".into()
                },
                (x - 0.15, y + 0.05),
                (FONT, 20).into_font(),
            )))?;
        }
    }
    root.present()?;
    Ok(())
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
