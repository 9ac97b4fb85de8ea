//! Pictures for people, the one place both binaries draw: the forward spectrum
//! `S(mu, Omega)` as a paper figure (`worker evaluate --spectrum-png`, the coordinator's
//! reports) and the report's charts ([`charts`]).
//!
//! - [`spectrum_png`]: data in, PNG file out. `mu / pi` on x (0..1), `Omega` on y (0..2.5), a
//!   logarithmic colour scale over at most [`MAX_DECADES`] decades with a colour bar labelled in
//!   decades, the cold-to-warm diverging map [`colormap::seismic`], the homogeneous column's
//!   dispersion [`Branch`] as a thin black line, axis labels and a title naming wave, window,
//!   taper and column.
//! - [`Branch`]: `Omega(mu)` of the homogeneous column (SPEC section 4), including the lower
//!   branch of the layer chain with rotations for S waves with friction.
//!
//! Text is drawn with DejaVu Sans, embedded in the binary (`assets/DejaVuSans.ttf`, Bitstream
//! Vera licence in `assets/LICENSE-DejaVu`), so no system font is needed.
//!
//! This crate does file IO (the PNGs) and nothing else: no HTTP, no threads, no simulation
//! (what it draws is computed by the caller).

pub mod charts;
pub mod colormap;
mod dispersion;

use std::f64::consts::PI;
use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontStyle;

pub use dispersion::Branch;

use physics::evaluation::PreparedExperiment;
use physics::experiment::{ColumnShape, Taper, Wave, Window};
use physics::spectrum::Grid;
use physics::{Error, Result};

/// The colour scale spans at most this many decades below its top (the paper's figures span
/// seven to eight orders of magnitude); cells below are drawn in the bottom colour.
pub const MAX_DECADES: i32 = 8;
/// `mu / pi` range of the picture.
pub const MU_RANGE: (f64, f64) = (0.0, 1.0);
/// `Omega` range of the picture.
pub const OMEGA_RANGE: (f64, f64) = (0.0, 2.5);
/// Picture size, pixels.
pub const SIZE: (u32, u32) = (1500, 1150);

/// The font family of every picture, the embedded DejaVu Sans (the one copy of it in the
/// workspace: the coordinator's figures use it through [`register_font`] too).
pub const FONT: &str = "sans-serif";
static DEJAVU: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// What the picture says about the run besides the spectrum itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlotInfo {
    /// P or S.
    pub wave: Wave,
    /// Detector or full window.
    pub window: Window,
    /// Taper applied before the DFT.
    pub taper: Taper,
    /// The column (K x K x N cells, Nc crystal layers).
    pub column: ColumnShape,
    /// The homogeneous dispersion branch to overlay.
    pub branch: Branch,
}

impl PlotInfo {
    /// Everything from a prepared experiment; the branch from its prepared column
    /// ([`Branch::homogeneous`]).
    pub fn of(prep: &PreparedExperiment) -> PlotInfo {
        let e = &prep.experiment;
        PlotInfo {
            wave: e.wave,
            window: e.window,
            taper: e.taper,
            column: e.column,
            branch: Branch::homogeneous(e.wave, &prep.column),
        }
    }

    /// The two title lines.
    pub fn title(&self) -> (String, String) {
        let wave = match self.wave {
            Wave::P => "P wave",
            Wave::S => "S wave",
        };
        let window = match self.window {
            Window::Detector => "detector window",
            Window::Full => "full window",
        };
        let taper = match self.taper {
            Taper::None => "no taper",
            Taper::Hann => "Hann taper",
        };
        let c = &self.column;
        (
            format!("Forward spectrum, {wave}, {window}, {taper}"),
            format!(
                "column of {} × {} × {} cells (K × K × N), {} crystal cell layers",
                c.k, c.k, c.n, c.crystal
            ),
        )
    }
}

/// The decades `(low, high)` of the colour scale for `grid`: `high = ceil(log10 max S)` over
/// the cells in the picture, `low` the larger of `high - MAX_DECADES` and
/// `floor(log10 min S)` over the positive cells, at least one decade below `high`.
/// `(-1, 0)` when no cell is positive.
pub fn decades(grid: &Grid) -> (i32, i32) {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for (i, &mu) in grid.mu_over_pi.iter().enumerate() {
        if mu > MU_RANGE.1 + 1e-9 {
            continue;
        }
        for (j, &om) in grid.omega.iter().enumerate() {
            if om - 0.5 * grid.d_omega > OMEGA_RANGE.1 {
                continue;
            }
            let s = grid.energy[i * grid.omega.len() + j];
            if s > 0.0 && s.is_finite() {
                lo = lo.min(s);
                hi = hi.max(s);
            }
        }
    }
    if hi <= 0.0 {
        return (-1, 0);
    }
    let high = hi.log10().ceil() as i32;
    let low = (lo.log10().floor() as i32)
        .max(high - MAX_DECADES)
        .min(high - 1);
    (low, high)
}

/// `10^e` with a Unicode superscript exponent, e.g. `10⁻¹²`.
pub fn decade_label(e: i32) -> String {
    let sup: String = e
        .to_string()
        .chars()
        .map(|c| match c {
            '-' => '⁻',
            '0' => '⁰',
            '1' => '¹',
            '2' => '²',
            '3' => '³',
            '4' => '⁴',
            '5' => '⁵',
            '6' => '⁶',
            '7' => '⁷',
            '8' => '⁸',
            _ => '⁹',
        })
        .collect();
    format!("10{sup}")
}

/// Registers the embedded font as [`FONT`] with plotters (once per process); `false` if it
/// did not load.
pub fn register_font() -> bool {
    static DONE: OnceLock<bool> = OnceLock::new();
    *DONE.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, DEJAVU).is_ok())
}

fn font_ready() -> Result<()> {
    if register_font() {
        Ok(())
    } else {
        Err(Error::Simulation(
            "plot: the embedded DejaVu Sans font did not load".into(),
        ))
    }
}

fn draw_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::invalid(
        "spectrum_png",
        format!("cannot draw {}: {e}", path.display()),
    )
}

/// Draws the forward spectrum `grid` (rows `mu`, columns `Omega`, as
/// [`Spectrum::energy`](physics::spectrum::Spectrum::energy) returns it) to a PNG at `path`.
///
/// Each cell is drawn as the rectangle of width `2 / n_z` (in `mu / pi`) and height `dOmega`
/// centred on its grid point, clipped to the picture. Errors: an inconsistent or empty grid
/// ([`Error::Invalid`], field `spectrum`), a file that cannot be written (field
/// `spectrum_png`).
pub fn spectrum_png(path: &Path, grid: &Grid, info: &PlotInfo) -> Result<()> {
    if grid.mu_over_pi.is_empty()
        || grid.omega.is_empty()
        || grid.mu_over_pi.len().checked_mul(grid.omega.len()) != Some(grid.energy.len())
    {
        return Err(Error::invalid(
            "spectrum",
            format!(
                "grid of {} x {} cells has {} values",
                grid.mu_over_pi.len(),
                grid.omega.len(),
                grid.energy.len()
            ),
        ));
    }
    font_ready()?;
    // Open the file first, for a plain IO error; the backend replaces it on present().
    std::fs::File::create(path).map_err(|e| {
        Error::invalid(
            "spectrum_png",
            format!("cannot write {}: {e}", path.display()),
        )
    })?;
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    draw(&root, grid, info).map_err(|e| draw_err(path, e))?;
    root.present().map_err(|e| draw_err(path, e))?;
    Ok(())
}

type DrawResult<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// Pixel layout: title band, plot, colour bar.
const TITLE_H: u32 = 120;
const MARGIN_TOP: u32 = 20;
const X_LABEL_H: u32 = 95;
const Y_LABEL_W: u32 = 130;
const BAR_W: u32 = 270;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    grid: &Grid,
    info: &PlotInfo,
) -> DrawResult<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (title_area, body) = root.split_vertically(TITLE_H);
    let (line1, line2) = info.title();
    let (w, _) = title_area.dim_in_pixel();
    let centre = Pos::new(HPos::Center, VPos::Center);
    title_area.draw(&Text::new(
        line1,
        (w as i32 / 2, 42),
        (FONT, 38).into_font().color(&BLACK).pos(centre),
    ))?;
    title_area.draw(&Text::new(
        line2,
        (w as i32 / 2, 92),
        (FONT, 30).into_font().color(&BLACK).pos(centre),
    ))?;

    let (plot_area, bar_area) = body.split_horizontally(body.dim_in_pixel().0 - BAR_W);
    let (low, high) = decades(grid);
    draw_spectrum(&plot_area, grid, info, (low, high))?;
    draw_colour_bar(&bar_area, (low, high))?;
    Ok(())
}

fn draw_spectrum<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    grid: &Grid,
    info: &PlotInfo,
    (low, high): (i32, i32),
) -> DrawResult<()>
where
    DB::ErrorType: 'static,
{
    let (x0, x1) = MU_RANGE;
    let (y0, y1) = OMEGA_RANGE;
    let mut chart = ChartBuilder::on(area)
        .margin_top(MARGIN_TOP)
        .margin_left(20)
        .margin_right(30)
        .x_label_area_size(X_LABEL_H)
        .y_label_area_size(Y_LABEL_W)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .disable_mesh()
        // plotters' round steps: 0.2 on 0..1, 0.5 on 0..2.5.
        .x_labels(6)
        .y_labels(6)
        .x_desc("μ / π")
        .x_label_formatter(&|v| format!("{v:.1}"))
        .y_label_formatter(&|v| format!("{v:.1}"))
        .label_style((FONT, 30).into_font())
        .axis_desc_style((FONT, 34).into_font())
        .set_all_tick_mark_size(10)
        .axis_style(BLACK.stroke_width(2))
        .draw()?;

    // Cells: half-widths in the picture's units.
    let half_mu = if grid.mu_over_pi.len() > 1 {
        0.5 * (grid.mu_over_pi[1] - grid.mu_over_pi[0])
    } else {
        0.5
    };
    let half_om = 0.5 * grid.d_omega;
    let span = f64::from(high - low);
    let n_om = grid.omega.len();
    let mut cells = Vec::new();
    for (i, &mu) in grid.mu_over_pi.iter().enumerate() {
        let (a, b) = ((mu - half_mu).max(x0), (mu + half_mu).min(x1));
        if a >= b {
            continue;
        }
        for (j, &om) in grid.omega.iter().enumerate() {
            let (c, d) = ((om - half_om).max(y0), (om + half_om).min(y1));
            if c >= d {
                continue;
            }
            let s = grid.energy[i * n_om + j];
            let t = if s > 0.0 {
                (s.log10() - f64::from(low)) / span
            } else {
                0.0
            };
            let [r, g, bl] = colormap::seismic(t);
            cells.push(Rectangle::new(
                [(a, c), (b, d)],
                RGBColor(r, g, bl).filled(),
            ));
        }
    }
    chart.draw_series(cells)?;

    let branch = info.branch;
    let points = (0..=600).map(|i| {
        let x = x0 + (x1 - x0) * i as f64 / 600.0;
        (x, branch.omega(PI * x).min(y1))
    });
    chart
        .draw_series(LineSeries::new(points, BLACK.stroke_width(2)))?
        .label(branch.label())
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 40, y)], BLACK.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .margin(16)
        .legend_area_size(56)
        .label_font((FONT, 26).into_font())
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;

    // Frame the plotting area.
    chart
        .plotting_area()
        .draw(&Rectangle::new([(x0, y0), (x1, y1)], BLACK.stroke_width(2)))?;
    // The y label, with a real subscript: Ω = ω / ω_ref.
    let (_, h) = area.dim_in_pixel();
    let yc = (MARGIN_TOP + (h - MARGIN_TOP - X_LABEL_H) / 2) as i32;
    rotated_label(area, 48, yc, &[("Ω = ω / ω", 34, 0), ("ref", 24, 9)])?;
    Ok(())
}

fn draw_colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (low, high): (i32, i32),
) -> DrawResult<()>
where
    DB::ErrorType: 'static,
{
    let mut bar = ChartBuilder::on(area)
        .margin_top(MARGIN_TOP)
        .margin_left(10)
        .margin_right(20)
        .set_label_area_size(LabelAreaPosition::Bottom, X_LABEL_H)
        .set_label_area_size(LabelAreaPosition::Right, 190)
        .build_cartesian_2d(0.0..1.0, f64::from(low)..f64::from(high))?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        // One label per decade: at most MAX_DECADES + 1 points makes plotters step by 1 (or
        // by a round fraction for a one-decade bar, whose fractional ticks stay unlabelled).
        .y_labels((high - low + 1) as usize)
        .y_label_formatter(&|e| {
            if (e - e.round()).abs() < 1e-9 {
                decade_label(e.round() as i32)
            } else {
                String::new()
            }
        })
        .label_style((FONT, 28).into_font())
        .axis_desc_style((FONT, 30).into_font())
        .set_all_tick_mark_size(10)
        .axis_style(BLACK.stroke_width(2))
        .draw()?;
    let steps = 400;
    let span = f64::from(high - low);
    bar.draw_series((0..steps).map(|i| {
        let t0 = i as f64 / steps as f64;
        let t1 = (i + 1) as f64 / steps as f64;
        let [r, g, b] = colormap::seismic(0.5 * (t0 + t1));
        Rectangle::new(
            [
                (0.0, f64::from(low) + span * t0),
                (1.0, f64::from(low) + span * t1),
            ],
            RGBColor(r, g, b).filled(),
        )
    }))?;
    bar.plotting_area().draw(&Rectangle::new(
        [(0.0, f64::from(low)), (1.0, f64::from(high))],
        BLACK.stroke_width(2),
    ))?;
    let (w, h) = area.dim_in_pixel();
    let yc = (MARGIN_TOP + (h - MARGIN_TOP - X_LABEL_H) / 2) as i32;
    rotated_label(
        area,
        w as i32 - 62,
        yc,
        &[("forward spectral energy  S = |V|²  (m² s⁻²)", 30, 0)],
    )?;
    Ok(())
}

/// Text read from bottom to top, centred on `(x, yc)` of `area`: `parts` are
/// `(text, size, shift)`, drawn one after the other, each `shift` pixels towards the
/// baseline's lower side (a subscript).
fn rotated_label<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    x: i32,
    yc: i32,
    parts: &[(&str, u32, i32)],
) -> DrawResult<()>
where
    DB::ErrorType: 'static,
{
    let anchor = Pos::new(HPos::Left, VPos::Center);
    let mut widths = Vec::with_capacity(parts.len());
    for &(text, size, _) in parts {
        let style = TextStyle::from((FONT, size).into_font());
        widths.push(area.estimate_text_size(text, &style)?.0 as i32);
    }
    // Rotate270 turns the text's +x into screen -y and its +y (down) into screen +x.
    let mut y = yc + widths.iter().sum::<i32>() / 2;
    for (&(text, size, shift), w) in parts.iter().zip(widths) {
        let style = (FONT, size)
            .into_font()
            .transform(FontTransform::Rotate270)
            .color(&BLACK)
            .pos(anchor);
        area.draw(&Text::new(text, (x + shift, y), style))?;
        y -= w;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(energy: Vec<f64>, rows: usize, cols: usize) -> Grid {
        Grid {
            mu_over_pi: (0..rows)
                .map(|p| 2.0 * p as f64 / (2 * (rows - 1)) as f64)
                .collect(),
            omega: (0..cols)
                .map(|q| 8.0 * q as f64 / (2 * cols) as f64)
                .collect(),
            d_mu: PI / (rows - 1) as f64,
            d_omega: 8.0 / (2 * cols) as f64,
            energy,
        }
    }

    #[test]
    fn decade_labels() {
        assert_eq!(decade_label(0), "10⁰");
        assert_eq!(decade_label(-12), "10⁻¹²");
        assert_eq!(decade_label(7), "10⁷");
        assert_eq!(decade_label(-3), "10⁻³");
    }

    #[test]
    fn decades_span_the_data_at_most_max() {
        // Values 1e-20 .. 3e-3: top decade ceil(log10 3e-3) = -2, eight decades down = -10.
        let mut e = vec![1e-20; 6 * 8];
        e[5] = 3e-3;
        assert_eq!(decades(&grid(e.clone(), 6, 8)), (-10, -2));
        // A narrow range keeps its own floor: 2e-5 .. 3e-3 -> (-5, -2).
        let e: Vec<f64> = e.iter().map(|&x| x.max(2e-5)).collect();
        assert_eq!(decades(&grid(e, 6, 8)), (-5, -2));
        // All zero: a default decade.
        assert_eq!(decades(&grid(vec![0.0; 48], 6, 8)), (-1, 0));
        // A constant: one decade.
        assert_eq!(decades(&grid(vec![5.0; 48], 6, 8)), (0, 1));
    }

    #[test]
    fn spectrum_png_writes_a_png() {
        let (rows, cols) = (20, 30);
        let e: Vec<f64> = (0..rows * cols)
            .map(|i| 10f64.powf(-((i % cols) as f64) / 3.0))
            .collect();
        let g = grid(e, rows, cols);
        let info = PlotInfo {
            wave: Wave::P,
            window: Window::Full,
            taper: Taper::None,
            column: ColumnShape::default(),
            branch: Branch::Chain,
        };
        let dir = std::env::temp_dir().join(format!("plot-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("s.png");
        spectrum_png(&path, &g, &info).expect("draw");
        let bytes = std::fs::read(&path).expect("read");
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        std::fs::remove_dir_all(&dir).ok();
        // An inconsistent grid is refused, an unwritable path is an error, not a panic.
        let mut bad = g.clone();
        bad.energy.pop();
        let err = spectrum_png(&path, &bad, &info).expect_err("bad grid");
        assert_eq!(err.field(), Some("spectrum"));
        let err =
            spectrum_png(Path::new("/nonexistent/dir/s.png"), &g, &info).expect_err("bad path");
        assert_eq!(err.field(), Some("spectrum_png"));
    }
}
