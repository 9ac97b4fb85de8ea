//! Pictures for people, the one place both binaries draw: the forward spectrum
//! `S(mu, Omega)` as a paper figure (`worker evaluate --spectrum-png`, the coordinator's
//! reports) and the report's charts ([`charts`]).
//!
//! - [`spectrum_png`]: data in, PNG file out. `mu / pi` on x (0..1), `Omega = w / w_ref` on y
//!   over the whole range the grid has (up to Nyquist, 4), a logarithmic colour scale over at
//!   most [`MAX_DECADES`] decades on the sequential map [`colormap::viridis`] with a colour bar
//!   labelled in decades, the homogeneous column's dispersion [`Branch`] as a thin black line,
//!   the bands asked for outlined and labelled (`band Ω [a, b), μ/π [c, d)`), axis labels and
//!   a title naming wave, window, taper and column. [`spectra_png`]: several side by side on
//!   one colour scale (a job's best crystal beside the homogeneous column).
//! - Every drawing function returns the [`Frame`] of its charts: where the plotting area is
//!   and plotters' mapping from data to pixels, so a caller can find a point in the picture.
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
mod frame;
pub mod front;

use std::f64::consts::PI;
use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontStyle;

pub use dispersion::Branch;
pub use frame::Frame;

use physics::evaluation::PreparedExperiment;
use physics::experiment::{ColumnShape, Taper, Wave, Window};
use physics::spectrum::{Band, Grid};
use physics::{Error, Result};

/// The colour scale spans at most this many decades below its top (the paper's figures span
/// seven to eight orders of magnitude); cells below are drawn in the bottom colour.
pub const MAX_DECADES: i32 = 8;
/// `mu / pi` range of the picture.
pub const MU_RANGE: (f64, f64) = (0.0, 1.0);
/// The highest `Omega` a spectrum reaches (Nyquist, SPEC section 4): the picture shows the
/// grid's whole range, up to this.
pub const OMEGA_NYQUIST: f64 = 4.0;
/// Picture size of one spectrum, pixels ([`size`] for several side by side).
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
/// the cells in the picture (every `Omega` of the grid), `low` the larger of
/// `high - MAX_DECADES` and `floor(log10 min S)` over the positive cells, at least one decade
/// below `high`. `(-1, 0)` when no cell is positive.
pub fn decades(grid: &Grid) -> (i32, i32) {
    shared_decades(&[grid])
}

/// [`decades`] of several grids on one scale (the pictures drawn side by side): the lowest
/// and highest cell of them all.
pub fn shared_decades(grids: &[&Grid]) -> (i32, i32) {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for grid in grids {
        for (i, &mu) in grid.mu_over_pi.iter().enumerate() {
            if mu > MU_RANGE.1 + 1e-9 {
                continue;
            }
            for j in 0..grid.omega.len() {
                let s = grid.energy.get(i * grid.omega.len() + j).copied();
                if let Some(s) = s.filter(|s| *s > 0.0 && s.is_finite()) {
                    lo = lo.min(s);
                    hi = hi.max(s);
                }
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

/// The top of the picture's `Omega` axis for `grid`: its last cell's upper edge, at most
/// [`OMEGA_NYQUIST`] (the whole range the spectrum has).
pub fn omega_top(grid: &Grid) -> f64 {
    let last = grid.omega.last().copied().unwrap_or(OMEGA_NYQUIST);
    let top = last + 0.5 * grid.d_omega;
    if top.is_finite() && top > 0.0 {
        top.min(OMEGA_NYQUIST)
    } else {
        OMEGA_NYQUIST
    }
}

/// A band as the pictures label it: `band Ω [0.47, 0.79), μ/π [0, 1)`.
pub fn band_label(b: &Band) -> String {
    // Nine decimals at most: `0.2 * 3` is written 0.6.
    let r = |v: f64| (v * 1e9).round() / 1e9;
    format!(
        "band Ω [{}, {}), μ/π [{}, {})",
        r(b.omega.0),
        r(b.omega.1),
        r(b.mu_over_pi.0),
        r(b.mu_over_pi.1)
    )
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

/// One picture of a [`spectra_png`] figure: a spectrum and its caption above it (empty: none).
#[derive(Debug, Clone, Copy)]
pub struct Panel<'a> {
    /// The forward spectrum.
    pub grid: &'a Grid,
    /// What it is, e.g. `best crystal` or `homogeneous column`.
    pub caption: &'a str,
}

/// The colour of band outline `i` (red first, then white, orange, magenta): none of them is
/// on the viridis map, so an outline never melts into the cells it frames.
pub fn band_colour(i: usize) -> RGBColor {
    const COLOURS: [RGBColor; 4] = [
        RGBColor(255, 40, 40),
        RGBColor(255, 255, 255),
        RGBColor(255, 150, 0),
        RGBColor(255, 0, 255),
    ];
    COLOURS[i % COLOURS.len()]
}

/// Width of a band outline, pixels.
pub const BAND_STROKE: u32 = 4;

/// Length of a dash of a [`Stroke::Dashed`] outline and of the gap after it, pixels: long
/// enough that a dash reads as a line on cells of a few pixels, the gap wide enough to see.
pub const DASH: (f64, f64) = (18.0, 12.0);

/// How an outline is stroked. A filter's stop bands are solid and its pass bands dashed, so
/// the two goals read apart even where their colours are hard to tell (grey print, colour
/// blindness).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stroke {
    /// A closed line.
    Solid,
    /// Dashes of [`DASH`], each edge starting with one (the corners are always drawn).
    Dashed,
}

/// One band outlined on a spectrum: where, in which colour and stroke, and its legend text.
#[derive(Debug, Clone, PartialEq)]
pub struct Outline {
    /// The rectangle.
    pub band: Band,
    /// Its colour (keep it off viridis, as [`band_colour`]'s are).
    pub colour: RGBColor,
    /// Solid or dashed.
    pub stroke: Stroke,
    /// The legend entry.
    pub label: String,
}

/// A filter's pass-band colours (white, then cyan): off viridis and apart from the stop
/// bands' red, orange and magenta.
const PASS_COLOURS: [RGBColor; 2] = [RGBColor(255, 255, 255), RGBColor(0, 235, 255)];

impl Outline {
    /// `bands` as [`spectra_png`] outlines them: solid, colour [`band_colour`]`(i)`,
    /// labelled [`band_label`].
    pub fn plain(bands: &[Band]) -> Vec<Outline> {
        bands
            .iter()
            .enumerate()
            .map(|(i, b)| Outline {
                band: *b,
                colour: band_colour(i),
                stroke: Stroke::Solid,
                label: band_label(b),
            })
            .collect()
    }

    /// A filter's bands: the `stop` bands solid in red, orange, magenta (band colours 0, 2,
    /// 3), labelled `stop Ω ...`; the `pass` bands dashed in white, cyan, labelled
    /// `pass Ω ...`.
    pub fn filter(stop: &[Band], pass: &[Band]) -> Vec<Outline> {
        let text = |goal: &str, b: &Band| {
            let l = band_label(b);
            format!("{goal} {}", l.strip_prefix("band ").unwrap_or(&l))
        };
        let stops = stop.iter().enumerate().map(|(i, b)| Outline {
            band: *b,
            colour: band_colour([0, 2, 3][i % 3]),
            stroke: Stroke::Solid,
            label: text("stop", b),
        });
        let passes = pass.iter().enumerate().map(|(i, b)| Outline {
            band: *b,
            colour: PASS_COLOURS[i % PASS_COLOURS.len()],
            stroke: Stroke::Dashed,
            label: text("pass", b),
        });
        stops.chain(passes).collect()
    }
}

/// The size of a figure of `panels` spectra side by side.
pub fn size(panels: usize, note_lines: usize) -> (u32, u32) {
    let n = panels.max(1) as u32;
    (
        n * (SIZE.0 - BAR_W) + BAR_W,
        SIZE.1 + NOTE_H * note_lines as u32 + if panels > 1 { CAPTION_H } else { 0 },
    )
}

/// Draws the forward spectrum `grid` (rows `mu`, columns `Omega`, as
/// [`Spectrum::energy`](physics::spectrum::Spectrum::energy) returns it) to a PNG at `path`,
/// `bands` outlined and labelled. Returns the chart's [`Frame`].
///
/// Each cell is drawn as the rectangle of width `2 / n_z` (in `mu / pi`) and height `dOmega`
/// centred on its grid point, clipped to the picture. Errors: an inconsistent or empty grid
/// ([`Error::Invalid`], field `spectrum`), a file that cannot be written (field
/// `spectrum_png`).
pub fn spectrum_png(path: &Path, grid: &Grid, info: &PlotInfo, bands: &[Band]) -> Result<Frame> {
    let frames = spectra_png(path, &[Panel { grid, caption: "" }], info, bands, &[])?;
    frames
        .into_iter()
        .next()
        .ok_or_else(|| draw_err(path, "no chart drawn"))
}

/// Several spectra side by side on one colour scale ([`shared_decades`]) with one colour
/// bar, each with `bands` outlined, `note` lines under the title (e.g. the suppression in
/// the band). Returns the charts' frames, left to right.
pub fn spectra_png(
    path: &Path,
    panels: &[Panel<'_>],
    info: &PlotInfo,
    bands: &[Band],
    note: &[String],
) -> Result<Vec<Frame>> {
    spectra_png_outlined(path, panels, info, &Outline::plain(bands), note)
}

/// [`spectra_png`] with each band's outline given ([`Outline`]): a filter's stop and pass
/// bands in two strokes.
pub fn spectra_png_outlined(
    path: &Path,
    panels: &[Panel<'_>],
    info: &PlotInfo,
    outlines: &[Outline],
    note: &[String],
) -> Result<Vec<Frame>> {
    if panels.is_empty() {
        return Err(Error::invalid("spectrum", "no spectrum to draw"));
    }
    for p in panels {
        check_grid(p.grid)?;
    }
    font_ready()?;
    // Open the file first, for a plain IO error; the backend replaces it on present().
    std::fs::File::create(path).map_err(|e| {
        Error::invalid(
            "spectrum_png",
            format!("cannot write {}: {e}", path.display()),
        )
    })?;
    let root = BitMapBackend::new(path, size(panels.len(), note.len())).into_drawing_area();
    let frames = draw(&root, panels, info, outlines, note).map_err(|e| draw_err(path, e))?;
    root.present().map_err(|e| draw_err(path, e))?;
    Ok(frames)
}

fn check_grid(grid: &Grid) -> Result<()> {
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
    Ok(())
}

type DrawResult<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// Pixel layout: title band, plot, colour bar.
const TITLE_H: u32 = 120;
const NOTE_H: u32 = 44;
const CAPTION_H: u32 = 50;
const MARGIN_TOP: u32 = 20;
const X_LABEL_H: u32 = 95;
const Y_LABEL_W: u32 = 130;
const BAR_W: u32 = 270;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[Panel<'_>],
    info: &PlotInfo,
    outlines: &[Outline],
    note: &[String],
) -> DrawResult<Vec<Frame>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let title_h = TITLE_H + NOTE_H * note.len() as u32;
    let (title_area, body) = root.split_vertically(title_h);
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
    for (i, line) in note.iter().enumerate() {
        title_area.draw(&Text::new(
            line.as_str(),
            (w as i32 / 2, (TITLE_H + NOTE_H * i as u32) as i32 + 14),
            (FONT, 30).into_font().color(&BLACK).pos(centre),
        ))?;
    }

    let (plots, bar_area) = body.split_horizontally(body.dim_in_pixel().0 - BAR_W);
    let grids: Vec<&Grid> = panels.iter().map(|p| p.grid).collect();
    let scale = shared_decades(&grids);
    let top = grids
        .iter()
        .map(|g| omega_top(g))
        .chain(outlines.iter().map(|o| o.band.omega.1.min(OMEGA_NYQUIST)))
        .fold(0.0, f64::max);
    let areas = plots.split_evenly((1, panels.len()));
    let mut frames = Vec::with_capacity(panels.len());
    for (area, panel) in areas.iter().zip(panels) {
        let area = if panels.len() > 1 {
            let (cap, rest) = area.split_vertically(CAPTION_H);
            let (cw, _) = cap.dim_in_pixel();
            cap.draw(&Text::new(
                panel.caption,
                ((cw + Y_LABEL_W) as i32 / 2, CAPTION_H as i32 / 2 + 6),
                (FONT, 34).into_font().color(&BLACK).pos(centre),
            ))?;
            rest
        } else {
            area.clone()
        };
        frames.push(draw_spectrum(
            &area, panel.grid, info, outlines, scale, top,
        )?);
    }
    let bar_area = if panels.len() > 1 {
        bar_area.split_vertically(CAPTION_H).1
    } else {
        bar_area
    };
    draw_colour_bar(&bar_area, scale)?;
    Ok(frames)
}

fn draw_spectrum<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    grid: &Grid,
    info: &PlotInfo,
    outlines: &[Outline],
    (low, high): (i32, i32),
    y1: f64,
) -> DrawResult<Frame>
where
    DB::ErrorType: 'static,
{
    let (x0, x1) = MU_RANGE;
    let y0 = 0.0;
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
        // plotters' round steps: 0.2 on 0..1, 0.5 on 0..4.
        .x_labels(6)
        .y_labels(9)
        .x_desc("μ / π   (wavenumber μ = κh, in units of π)")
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
            let [r, g, bl] = colormap::viridis(t);
            cells.push(Rectangle::new(
                [(a, c), (b, d)],
                RGBColor(r, g, bl).filled(),
            ));
        }
    }
    chart.draw_series(cells)?;

    let branch = info.branch;
    let points: Vec<(f64, f64)> = (0..=600)
        .map(|i| {
            let x = x0 + (x1 - x0) * i as f64 / 600.0;
            (x, branch.omega(PI * x))
        })
        .collect();
    let mut first = true;
    for piece in frame::clip_polyline(&points, (x0, x1), (y0, y1)) {
        let series = chart.draw_series(LineSeries::new(piece, BLACK.stroke_width(2)))?;
        if std::mem::take(&mut first) {
            series.label(branch.label()).legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 40, y)], BLACK.stroke_width(2))
            });
        }
    }
    // Data units per pixel, to cut dashes of a fixed length in pixels.
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    let per_px = (
        (x1 - x0) / f64::from(pw.max(1)),
        (y1 - y0) / f64::from(ph.max(1)),
    );
    for o in outlines {
        let (b, colour) = (&o.band, o.colour);
        let (a0, a1) = (b.mu_over_pi.0.clamp(x0, x1), b.mu_over_pi.1.clamp(x0, x1));
        let (c0, c1) = (b.omega.0.clamp(y0, y1), b.omega.1.clamp(y0, y1));
        let style = colour.stroke_width(BAND_STROKE);
        let series = match o.stroke {
            Stroke::Solid => {
                chart.draw_series(std::iter::once(Rectangle::new([(a0, c0), (a1, c1)], style)))?
            }
            Stroke::Dashed => {
                let corners = [(a0, c0), (a1, c0), (a1, c1), (a0, c1), (a0, c0)];
                let dashes: Vec<_> = corners
                    .windows(2)
                    .flat_map(|e| dashes(e[0], e[1], per_px))
                    .map(|d| PathElement::new(d, style))
                    .collect();
                chart.draw_series(dashes)?
            }
        };
        let series = series.label(o.label.as_str());
        match o.stroke {
            Stroke::Solid => series.legend(move |(x, y)| {
                Rectangle::new([(x, y - 10), (x + 40, y + 10)], colour.stroke_width(3))
            }),
            Stroke::Dashed => series.legend(move |(x, y)| {
                let s = colour.stroke_width(3);
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, -10), (14, -10)], s)
                    + PathElement::new(vec![(26, -10), (40, -10)], s)
                    + PathElement::new(vec![(0, 10), (14, 10)], s)
                    + PathElement::new(vec![(26, 10), (40, 10)], s)
                    + PathElement::new(vec![(0, -10), (0, 10)], s)
                    + PathElement::new(vec![(40, -10), (40, 10)], s)
            }),
        };
    }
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
    rotated_label(
        area,
        48,
        yc,
        &[("frequency  Ω = ω / ω", 34, 0), ("ref", 24, 9)],
    )?;
    Ok(Frame::of(&chart))
}

/// The dashes of the segment `p`..`q` (data coordinates, `per_px` data units per pixel in x
/// and y): [`DASH`] on, then off, starting at `p`, the last cut at `q`.
pub(crate) fn dashes(p: (f64, f64), q: (f64, f64), per_px: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let len = ((q.0 - p.0) / per_px.0).hypot((q.1 - p.1) / per_px.1);
    if !(len.is_finite() && len > 0.0) {
        return Vec::new();
    }
    let at = |t: f64| (p.0 + (q.0 - p.0) * t, p.1 + (q.1 - p.1) * t);
    let period = DASH.0 + DASH.1;
    (0..)
        .map(|k| f64::from(k) * period)
        .take_while(|&start| start < len)
        .map(|start| vec![at(start / len), at(((start + DASH.0) / len).min(1.0))])
        .collect()
}

fn draw_colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (low, high): (i32, i32),
) -> DrawResult<()>
where
    DB::ErrorType: 'static,
{
    colour_bar(
        area,
        (low, high),
        (MARGIN_TOP, X_LABEL_H),
        (28, 30),
        "forward spectral energy  S = |V|²  (m² s⁻²)",
    )
}

/// A vertical viridis colour bar over decades `low..high` of `area`, one label per decade
/// (`10ᵏ`), `label` read upwards on its right; `(top, bottom)` margins and `(tick, label)`
/// font sizes.
pub(crate) fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (low, high): (i32, i32),
    (top, bottom): (u32, u32),
    (tick, text): (u32, u32),
    label: &str,
) -> DrawResult<()>
where
    DB::ErrorType: 'static,
{
    let (w, h) = area.dim_in_pixel();
    let mut bar = ChartBuilder::on(area)
        .margin_top(top)
        .margin_left(10)
        .margin_right(20)
        .set_label_area_size(LabelAreaPosition::Bottom, bottom)
        .set_label_area_size(LabelAreaPosition::Right, w.saturating_sub(100).min(190))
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
        .label_style((FONT, tick).into_font())
        .set_all_tick_mark_size(10)
        .axis_style(BLACK.stroke_width(2))
        .draw()?;
    let steps = 400;
    let span = f64::from(high - low);
    bar.draw_series((0..steps).map(|i| {
        let t0 = i as f64 / steps as f64;
        let t1 = (i + 1) as f64 / steps as f64;
        let [r, g, b] = colormap::viridis(0.5 * (t0 + t1));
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
    let yc = (top + (h - top - bottom) / 2) as i32;
    rotated_label(area, w as i32 - 62, yc, &[(label, text, 0)])?;
    Ok(())
}

/// Text read from bottom to top, centred on `(x, yc)` of `area`: `parts` are
/// `(text, size, shift)`, drawn one after the other, each `shift` pixels towards the
/// baseline's lower side (a subscript).
pub(crate) fn rotated_label<DB: DrawingBackend>(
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

    fn info() -> PlotInfo {
        PlotInfo {
            wave: Wave::P,
            window: Window::Full,
            taper: Taper::None,
            column: ColumnShape::default(),
            branch: Branch::Chain,
        }
    }

    /// A grid shaped as the worker's: `mu / pi = 2p / n_z`, `Omega = 8q / n_t`, `q < n_t / 2`.
    fn decaying(rows: usize, cols: usize) -> Grid {
        let e: Vec<f64> = (0..rows * cols)
            .map(|i| 10f64.powf(-((i % cols) as f64) / 3.0))
            .collect();
        grid(e, rows, cols)
    }

    /// PNG width and height, from the IHDR chunk.
    pub(crate) fn png_size(bytes: &[u8]) -> (u32, u32) {
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        (be(&bytes[16..20]), be(&bytes[20..24]))
    }

    /// Draws into an RGB buffer: `(pixels, frames)`.
    fn render(
        panels: &[Panel<'_>],
        bands: &[Band],
        note: &[String],
    ) -> (Vec<u8>, (u32, u32), Vec<Frame>) {
        render_outlined(panels, &Outline::plain(bands), note)
    }

    fn render_outlined(
        panels: &[Panel<'_>],
        outlines: &[Outline],
        note: &[String],
    ) -> (Vec<u8>, (u32, u32), Vec<Frame>) {
        assert!(register_font());
        let (w, h) = size(panels.len(), note.len());
        let mut buf = vec![0u8; (w * h * 3) as usize];
        let frames = {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            let f = draw(&root, panels, &info(), outlines, note).expect("draw");
            root.present().expect("present");
            f
        };
        (buf, (w, h), frames)
    }

    pub(crate) fn pixel(buf: &[u8], w: u32, (x, y): (i32, i32)) -> [u8; 3] {
        let i = 3 * (y as usize * w as usize + x as usize);
        [buf[i], buf[i + 1], buf[i + 2]]
    }

    /// Whether a pixel within `r` of `at` has colour `c`.
    fn near(buf: &[u8], w: u32, at: (i32, i32), r: i32, c: RGBColor) -> bool {
        (-r..=r)
            .any(|dx| (-r..=r).any(|dy| pixel(buf, w, (at.0 + dx, at.1 + dy)) == [c.0, c.1, c.2]))
    }

    #[test]
    fn frame_maps_data_as_the_chart_does() {
        // Frame::to_pixel is plotters' own mapping: compare with the chart's backend_coord.
        let mut buf = vec![0u8; 800 * 600 * 3];
        let root = BitMapBackend::with_buffer(&mut buf, (800, 600)).into_drawing_area();
        let chart = ChartBuilder::on(&root)
            .margin(17)
            .x_label_area_size(53)
            .y_label_area_size(61)
            .build_cartesian_2d(0.0..1.0, 0.0..3.875)
            .expect("chart");
        let frame = Frame::of(&chart);
        for &(x, y) in &[
            (0.0, 0.0),
            (1.0, 3.875),
            (0.3, 0.47),
            (0.6, 2.0),
            (0.999, 0.001),
        ] {
            assert_eq!(
                frame.to_pixel(x, y),
                chart.backend_coord(&(x, y)),
                "({x}, {y})"
            );
        }
    }

    #[test]
    fn spectrum_shows_the_whole_omega_range_and_the_band_where_it_is() {
        // n_t = 64: Omega up to 8 * 31 / 64 = 3.875, the last cell's edge 3.9375. The old
        // picture stopped at 2.5.
        let g = decaying(20, 32);
        let band = Band {
            omega: (0.47, 0.79),
            mu_over_pi: (0.2, 0.6),
        };
        let (buf, (w, h), frames) = render(
            &[Panel {
                grid: &g,
                caption: "",
            }],
            &[band],
            &[],
        );
        assert_eq!((w, h), SIZE);
        assert_eq!(frames.len(), 1);
        let f = &frames[0];
        assert!(
            (f.y.1 - omega_top(&g)).abs() < 1e-12 && f.y.1 > 3.9,
            "{:?}",
            f.y
        );
        assert_eq!(f.x, MU_RANGE);
        // The outline: its corners and the middle of each edge, in the outline's colour.
        let c = band_colour(0);
        let (a, b) = (band.mu_over_pi, band.omega);
        let points = [
            (a.0, b.0),
            (a.1, b.0),
            (a.0, b.1),
            (a.1, b.1),
            (0.5 * (a.0 + a.1), b.0),
            (0.5 * (a.0 + a.1), b.1),
            (a.0, 0.5 * (b.0 + b.1)),
            (a.1, 0.5 * (b.0 + b.1)),
        ];
        for (x, y) in points {
            let at = f.to_pixel(x, y);
            assert!(near(&buf, w, at, 2, c), "no outline at ({x}, {y}) = {at:?}");
        }
        // Well inside the band and far from it: no outline colour (cells are viridis).
        let inside = f.to_pixel(0.4, 0.63);
        assert!(!near(&buf, w, inside, 3, c));
        let away = f.to_pixel(0.9, 3.0);
        assert!(!near(&buf, w, away, 3, c));
        // The cells are viridis: the bottom-right cell (Omega ~ 0, high energy) is bright.
        let hot = pixel(&buf, w, f.to_pixel(0.95, 0.05));
        assert!(colormap::is_dark(pixel(&buf, w, f.to_pixel(0.9, 3.85))));
        assert!(!colormap::is_dark(hot), "{hot:?}");
    }

    /// A filter's outlines: the stop band's edges are solid in its colour all along; the
    /// pass band's are dashed (its colour at the corners and on part of each edge, not on
    /// all of it), and neither colour leaks into the other band's edges.
    #[test]
    fn filter_outlines_stop_solid_and_pass_dashed() {
        let g = decaying(20, 32);
        let stop = Band {
            omega: (0.5, 1.5),
            mu_over_pi: (0.1, 0.4),
        };
        let pass = Band {
            omega: (2.0, 3.5),
            mu_over_pi: (0.5, 0.9),
        };
        let outlines = Outline::filter(&[stop], &[pass]);
        assert_eq!(outlines[0].stroke, Stroke::Solid);
        assert_eq!(outlines[1].stroke, Stroke::Dashed);
        assert!(
            outlines[0].label.starts_with("stop Ω ["),
            "{}",
            outlines[0].label
        );
        assert!(
            outlines[1].label.starts_with("pass Ω ["),
            "{}",
            outlines[1].label
        );
        let (sc, pc) = (outlines[0].colour, outlines[1].colour);
        assert_ne!(sc, pc);
        let (buf, (w, _), frames) = render_outlined(
            &[Panel {
                grid: &g,
                caption: "",
            }],
            &outlines,
            &[],
        );
        let f = &frames[0];
        // Every pixel along an edge (bottom and left, corner to corner), whether it is in
        // colour `c` (within 1 px across the 4 px stroke).
        let along = |b: &Band, c: RGBColor| -> Vec<bool> {
            let (p0, p1) = (
                f.to_pixel(b.mu_over_pi.0, b.omega.0),
                f.to_pixel(b.mu_over_pi.1, b.omega.0),
            );
            let p2 = f.to_pixel(b.mu_over_pi.0, b.omega.1);
            let bottom = (p0.0 + 3..p1.0 - 3).map(|x| near(&buf, w, (x, p0.1), 1, c));
            let left = (p2.1 + 3..p0.1 - 3).map(|y| near(&buf, w, (p0.0, y), 1, c));
            bottom.chain(left).collect()
        };
        let solid = along(&stop, sc);
        assert!(solid.iter().all(|&on| on), "the stop outline has gaps");
        let dashed = along(&pass, pc);
        let on = dashed.iter().filter(|&&v| v).count() as f64 / dashed.len() as f64;
        // 18 px on, 12 off: about 60 % in colour, plus the stroke's round-off.
        assert!(on > 0.45 && on < 0.8, "pass outline {on} in colour");
        // Gaps of several pixels, not a solid line in another shade.
        let gaps = dashed.windows(2).filter(|p| p[0] && !p[1]).count();
        assert!(gaps >= 4, "{gaps} gaps");
        for (b, c) in [(&pass, pc), (&stop, sc)] {
            for (x, y) in [(b.mu_over_pi.0, b.omega.0), (b.mu_over_pi.1, b.omega.1)] {
                assert!(near(&buf, w, f.to_pixel(x, y), 2, c), "corner ({x}, {y})");
            }
        }
        assert!(
            !along(&pass, sc).iter().any(|&v| v),
            "stop colour on the pass band"
        );
        assert!(
            !along(&stop, pc).iter().any(|&v| v),
            "pass colour on the stop band"
        );
    }

    #[test]
    fn two_spectra_share_a_scale_and_both_show_the_band() {
        let best = grid(vec![1e-12; 20 * 32], 20, 32);
        let homogeneous = decaying(20, 32);
        assert_eq!(shared_decades(&[&best, &homogeneous]).1, 0);
        assert!(shared_decades(&[&best, &homogeneous]).0 <= -8);
        let band = Band {
            omega: (0.0, 2.0),
            mu_over_pi: (0.6, 0.8),
        };
        let note = vec!["suppression in the band: −20.0 dB".to_owned()];
        let (buf, (w, h), frames) = render(
            &[
                Panel {
                    grid: &best,
                    caption: "best crystal",
                },
                Panel {
                    grid: &homogeneous,
                    caption: "homogeneous column",
                },
            ],
            &[band],
            &note,
        );
        assert_eq!((w, h), size(2, 1));
        assert_eq!(frames.len(), 2);
        assert!(frames[0].pixels.0.end <= frames[1].pixels.0.start);
        for f in &frames {
            for (x, y) in [(0.6, 0.0), (0.8, 2.0), (0.7, 2.0), (0.6, 1.0)] {
                assert!(near(&buf, w, f.to_pixel(x, y), 2, band_colour(0)));
            }
        }
        // One scale: the best's uniform 1e-12 is the bottom colour there, not its own top.
        let cell = pixel(&buf, w, frames[0].to_pixel(0.3, 3.0));
        assert_eq!(cell, colormap::viridis(0.0));
    }

    #[test]
    fn spectrum_png_writes_a_png() {
        let g = decaying(20, 30);
        let info = info();
        // PLOT_TEST_OUT=DIR keeps the pictures there, to look at.
        let keep = std::env::var_os("PLOT_TEST_OUT");
        let dir = keep.clone().map_or_else(
            || std::env::temp_dir().join(format!("plot-test-{}", std::process::id())),
            std::path::PathBuf::from,
        );
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("s.png");
        let band = Band::stripe(4);
        spectrum_png(&path, &g, &info, &[band]).expect("draw");
        let bytes = std::fs::read(&path).expect("read");
        assert_eq!(png_size(&bytes), SIZE);
        let two = dir.join("two.png");
        let panels = [
            Panel {
                grid: &g,
                caption: "a",
            },
            Panel {
                grid: &g,
                caption: "b",
            },
        ];
        spectra_png(&two, &panels, &info, &[band], &["x".into()]).expect("draw two");
        assert_eq!(png_size(&std::fs::read(&two).expect("read")), size(2, 1));
        if keep.is_none() {
            std::fs::remove_dir_all(&dir).ok();
        }
        // An inconsistent grid is refused, an unwritable path is an error, not a panic.
        let mut bad = g.clone();
        bad.energy.pop();
        let err = spectrum_png(&path, &bad, &info, &[]).expect_err("bad grid");
        assert_eq!(err.field(), Some("spectrum"));
        let err = spectrum_png(Path::new("/nonexistent/dir/s.png"), &g, &info, &[])
            .expect_err("bad path");
        assert_eq!(err.field(), Some("spectrum_png"));
    }

    #[test]
    fn band_labels() {
        let b = Band {
            omega: (0.47, 0.79),
            mu_over_pi: (0.0, 1.0),
        };
        assert_eq!(band_label(&b), "band Ω [0.47, 0.79), μ/π [0, 1)");
    }
}
