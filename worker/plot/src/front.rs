//! The front of a filter (`coordinator report`, a group of filter jobs): what a crystal
//! gives up in its stop bands to keep its pass bands, one designed crystal per floor `tau`.
//! Both axes are `Theta = L(X) / L(X0)` on log scales, because the objective reads them in
//! decades (SPEC section 6): down is more suppression, right is more transmission; the
//! floors are vertical lines, so a design whose pass points lie left of its own floor
//! missed it. An unconstrained design (the stop band searched alone) is drawn with a
//! distinct marker: the front's end where nothing is asked of the pass bands.

use std::ops::Range;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::charts::Drawn;
use crate::FONT;

/// Size of [`front_figure`], pixels.
pub const FRONT_FIGURE_SIZE: (u32, u32) = (1200, 850);

/// One designed crystal on the front.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontDesign {
    /// What the point is labelled with (`τ = 0.5`, or the unconstrained job's id).
    pub label: String,
    /// The stop bands' `Theta`, their geometric mean `10^(mean log10 Theta_s)` (the
    /// quantity the objective's first term minimises).
    pub stop: f64,
    /// `Theta` of every pass band, in the order of the figure's pass band names.
    pub pass: Vec<f64>,
}

/// Pass band colours (Okabe and Ito's, as the trace charts): band `k` is `PASS[k % 6]`.
const PASS: [RGBColor; 6] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
];

/// The colour of pass band `k` on the front.
pub fn pass_colour(k: usize) -> RGBColor {
    PASS[k % PASS.len()]
}

/// Where the front's data landed: the data ranges of both axes and the pixel of every
/// drawn design's pass points (`[design][band]`), so a test can look at them.
#[derive(Debug, Clone)]
pub struct FrontFrame {
    /// Pass `Theta` range (x).
    pub x: Range<f64>,
    /// Stop `Theta` range (y).
    pub y: Range<f64>,
    /// Pixel of each design's point per pass band (`None`: not drawable).
    pub points: Vec<Vec<Option<(i32, i32)>>>,
}

/// Draws the front into the PNG `path` ([`FRONT_FIGURE_SIZE`]): per pass band (named
/// `pass_names`) one colour, the designs as filled circles joined in the given order (the
/// caller sorts them by floor), each labelled; `floors` as dashed vertical lines; the
/// `reference` design as crosses of the same colours. Designs at the same place are
/// labelled once with every label (a floor the unconstrained design meets anyway gives
/// its design again). Non-finite and non-positive values are left out (a log axis has no
/// place for them); nothing drawable is an error.
pub fn front_figure(
    path: &Path,
    title: &str,
    pass_names: &[String],
    designs: &[FrontDesign],
    floors: &[f64],
    reference: Option<&FrontDesign>,
) -> Drawn {
    let root = BitMapBackend::new(path, FRONT_FIGURE_SIZE).into_drawing_area();
    draw_front(&root, title, pass_names, designs, floors, reference)?;
    root.present()?;
    Ok(())
}

fn usable(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// [`front_figure`] on any bitmap area.
pub fn draw_front<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    pass_names: &[String],
    designs: &[FrontDesign],
    floors: &[f64],
    reference: Option<&FrontDesign>,
) -> std::result::Result<FrontFrame, Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let all = designs.iter().chain(reference);
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for d in all {
        if !usable(d.stop) {
            continue;
        }
        for &p in d.pass.iter().filter(|&&p| usable(p)) {
            x0 = x0.min(p);
            x1 = x1.max(p);
            y0 = y0.min(d.stop);
            y1 = y1.max(d.stop);
        }
    }
    if !x0.is_finite() {
        return Err("nothing to draw: no design with a positive stop and pass Θ".into());
    }
    for &f in floors.iter().filter(|&&f| usable(f)) {
        x0 = x0.min(f);
        x1 = x1.max(f);
    }
    // A fifth of a decade of room on every side (and some width when all is one point),
    // more at the top for the labels.
    let pad = |a: f64, b: f64, below: f64, above: f64| {
        let (la, lb) = (a.log10(), b.log10());
        let extra = (0.3 - (lb - la)).max(0.0) / 2.0;
        10f64.powf(la - below - extra)..10f64.powf(lb + above + extra)
    };
    let x = pad(x0, x1, 0.15, 0.15);
    let y = pad(y0, y1, 0.2, 0.35);
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 28))
        .margin(25)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(x.clone().log_scale(), y.clone().log_scale())?;
    chart
        .configure_mesh()
        .x_desc("pass Θ = L(X, Γp) / L(X0, Γp)  (log scale)")
        .y_desc("stop Θ (geometric mean over stop bands, log scale)")
        .x_label_formatter(&|v| format!("{v:.2}"))
        .y_label_formatter(&|v| format!("{v:.3}"))
        .label_style((FONT, 18))
        .axis_desc_style((FONT, 20))
        .draw()?;

    let grey = RGBColor(120, 120, 120);
    for (i, &f) in floors.iter().filter(|&&f| usable(f)).enumerate() {
        let line =
            DashedLineSeries::new(vec![(f, y.start), (f, y.end)], 8, 6, grey.stroke_width(2));
        let s = chart.draw_series(line)?;
        if i == 0 {
            s.label("floors τ (pass Θ must stay right of its own)")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], grey));
        }
        chart.draw_series(std::iter::once(Text::new(
            format!("τ={f}"),
            (f, y.end),
            (FONT, 16).into_font().color(&grey),
        )))?;
    }

    let mut points = vec![vec![None; pass_names.len()]; designs.len()];
    for (k, name) in pass_names.iter().enumerate() {
        let c = pass_colour(k);
        let pts: Vec<(usize, (f64, f64))> = designs
            .iter()
            .enumerate()
            .filter_map(|(i, d)| {
                let p = *d.pass.get(k)?;
                (usable(p) && usable(d.stop)).then_some((i, (p, d.stop)))
            })
            .collect();
        chart.draw_series(LineSeries::new(
            pts.iter().map(|p| p.1),
            c.mix(0.5).stroke_width(2),
        ))?;
        chart
            .draw_series(pts.iter().map(|&(_, p)| Circle::new(p, 8, c.filled())))?
            .label(format!("{name}: designs"))
            .legend(move |(x, y)| Circle::new((x + 15, y), 8, c.filled()));
        // One label per place: designs that landed on the same crystal share it.
        let mut placed: Vec<((f64, f64), Vec<&str>)> = Vec::new();
        for &(i, p) in &pts {
            let same =
                |q: &(f64, f64)| (q.0 / p.0 - 1.0).abs() < 1e-9 && (q.1 / p.1 - 1.0).abs() < 1e-9;
            match placed.iter_mut().find(|(q, _)| same(q)) {
                Some((_, labels)) => labels.push(&designs[i].label),
                None => placed.push((p, vec![&designs[i].label])),
            }
        }
        for (p, labels) in &placed {
            chart.draw_series(std::iter::once(
                EmptyElement::at(*p)
                    + Text::new(
                        labels.join(", "),
                        (12, -22 - 20 * k as i32),
                        (FONT, 16).into_font().color(&c),
                    ),
            ))?;
        }
        for (i, p) in pts {
            points[i][k] = Some(chart.backend_coord(&p));
        }
        if let Some(r) = reference {
            let Some(&p) = r.pass.get(k) else { continue };
            if !(usable(p) && usable(r.stop)) {
                continue;
            }
            chart
                .draw_series(std::iter::once(Cross::new(
                    (p, r.stop),
                    11,
                    c.stroke_width(4),
                )))?
                .label(format!("{name}: {}", r.label))
                .legend(move |(x, y)| Cross::new((x + 15, y), 8, c.stroke_width(4)));
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 18))
        .draw()?;
    Ok(FrontFrame { x, y, points })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn design(label: &str, stop: f64, pass: &[f64]) -> FrontDesign {
        FrontDesign {
            label: label.into(),
            stop,
            pass: pass.to_vec(),
        }
    }

    #[test]
    fn every_design_is_drawn_where_its_thetas_are_in_its_band_colour() {
        assert!(crate::register_font());
        let (w, h) = FRONT_FIGURE_SIZE;
        let mut buf = vec![0u8; (w * h * 3) as usize];
        let names = ["Γ1".to_string(), "Γ2".to_string()];
        let designs = [
            design("τ=0.1", 0.05, &[0.3, 0.6]),
            design("τ=0.5", 0.08, &[0.52, 0.9]),
            design("τ=0.9", 0.3, &[0.91, 1.2]),
            design("bad", f64::NAN, &[0.5, 0.5]),
        ];
        let reference = design("unconstrained", 0.04, &[0.2, 0.45]);
        let frame = {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            let f = draw_front(
                &root,
                "front",
                &names,
                &designs,
                &[0.1, 0.5, 0.9],
                Some(&reference),
            )
            .expect("draw");
            root.present().expect("present");
            f
        };
        // The axes hold every point and floor.
        assert!(frame.x.start < 0.1 && frame.x.end > 1.2, "{:?}", frame.x);
        assert!(frame.y.start < 0.04 && frame.y.end > 0.3, "{:?}", frame.y);
        assert_eq!(frame.points[3], vec![None, None], "NaN is not drawn");
        let pixel = |(x, y): (i32, i32)| {
            let i = 3 * (y as usize * w as usize + x as usize);
            RGBColor(buf[i], buf[i + 1], buf[i + 2])
        };
        for (i, row) in frame.points[..3].iter().enumerate() {
            for (k, p) in row.iter().enumerate() {
                let p = p.unwrap_or_else(|| panic!("design {i} band {k} not drawn"));
                assert_eq!(pixel(p), pass_colour(k), "design {i} band {k} at {p:?}");
            }
        }
        // Higher stop Θ is higher up, higher pass Θ further right.
        let (a, b) = (frame.points[0][0], frame.points[2][0]);
        let (a, b) = (a.expect("a"), b.expect("b"));
        assert!(b.0 > a.0 && b.1 < a.1, "{a:?} {b:?}");
    }

    #[test]
    fn nothing_drawable_is_an_error() {
        let mut buf = vec![0u8; 300 * 200 * 3];
        let root = BitMapBackend::with_buffer(&mut buf, (300, 200)).into_drawing_area();
        let nothing = [design("x", 0.0, &[0.5]), design("y", 0.5, &[f64::NAN])];
        assert!(draw_front(&root, "t", &["Γ1".into()], &nothing, &[0.5], None).is_err());
    }
}
