//! Evaluation rows as CSV, one writer for the report's `evaluations.csv` and
//! `GET /v1/jobs/{id}/evaluations.csv`. Floats are written shortest-round-trip (they parse
//! back to the stored bits); a non-finite value is written `NaN`/`inf`, a missing one empty.

use std::fmt::Write as _;

use crate::objective::same_band;
use crate::spec::stripes;

/// The columns: `seq,source,worker,elapsed_s,band_energy,value,x0..x{n-1},d0..d{n-1},
/// created_at,phase,start,step`, with `stripes` `L_Gamma_1..L_Gamma_5` after them (each
/// row's band energy of SPEC's five stripes, empty for a failed simulation), and last
/// `g0..g{n-1}`, the row's `gradient` (`d value / d d_i`; empty when none was computed).
/// A filter job's rows then carry `L_stop0..L_stop{s-1},L_pass0..L_pass{p-1}`: its
/// `band_energies`, `L(X, b)` of every objective band in the objective's order (stop bands,
/// then pass bands), exactly the JSON's numbers (what `value`, F, is computed from; empty
/// when the row has none). A band job has no such columns.
/// New columns go last, so a reader that picks columns by position keeps its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Columns {
    /// `n`, the number of unknowns (and of crystal densities).
    pub dimension: usize,
    /// Whether the five stripes' energies follow.
    pub stripes: bool,
    /// A filter's stop bands (`L_stop` columns); 0 for a band job.
    pub stops: usize,
    /// A filter's pass bands (`L_pass` columns).
    pub passes: usize,
}

impl Columns {
    /// The columns of job `spec`'s rows: `n` of its map, a filter's band energies.
    pub fn of(spec: &crate::spec::JobSpec, stripes: bool) -> Columns {
        let o = &spec.objective;
        let (stops, passes) = if o.is_filter() {
            let stops = (0..o.bands().len())
                .filter(|&i| o.goal(i) == proto::Goal::Stop)
                .count();
            (stops, o.bands().len() - stops)
        } else {
            (0, 0)
        };
        Columns {
            dimension: spec.dimension,
            stripes,
            stops,
            passes,
        }
    }

    /// The header line.
    pub fn header(&self) -> String {
        let mut out = String::from("seq,source,worker,elapsed_s,band_energy,value");
        for i in 0..self.dimension {
            let _ = write!(out, ",x{i}");
        }
        for i in 0..self.dimension {
            let _ = write!(out, ",d{i}");
        }
        out.push_str(",created_at,phase,start,step");
        if self.stripes {
            for k in 1..=5 {
                let _ = write!(out, ",L_Gamma_{k}");
            }
        }
        for i in 0..self.dimension {
            let _ = write!(out, ",g{i}");
        }
        for i in 0..self.stops {
            let _ = write!(out, ",L_stop{i}");
        }
        for i in 0..self.passes {
            let _ = write!(out, ",L_pass{i}");
        }
        out.push('\n');
        out
    }

    /// One row's line, appended to `out`; `bands`: the row's stored band energies.
    pub fn write_row(
        &self,
        out: &mut String,
        r: &proto::EvaluationRow,
        bands: &[(proto::Band, Option<f64>)],
    ) {
        let source = match r.source {
            proto::EvaluationSource::Worker => "worker",
            proto::EvaluationSource::Cache => "cache",
        };
        let _ = write!(
            out,
            "{},{source},{},{:?},{:?},{:?}",
            r.seq,
            r.worker.as_deref().unwrap_or(""),
            r.elapsed_s,
            r.band_energy,
            r.value
        );
        for v in r.x.iter().chain(&r.densities) {
            let _ = write!(out, ",{v:?}");
        }
        let _ = write!(out, ",{},{},{},{}", r.created_at, r.phase, r.start, r.step);
        if self.stripes {
            for stripe in &stripes() {
                match bands.iter().find(|(b, _)| same_band(b, stripe)) {
                    Some((_, Some(e))) => {
                        let _ = write!(out, ",{e:?}");
                    }
                    _ => out.push(','),
                }
            }
        }
        match &r.gradient {
            Some(g) => {
                for v in g {
                    let _ = write!(out, ",{v:?}");
                }
            }
            None => out.push_str(&",".repeat(self.dimension)),
        }
        let energies = r.band_energies.as_deref().unwrap_or(&[]);
        for i in 0..self.stops + self.passes {
            match energies.get(i) {
                Some(e) => {
                    let _ = write!(out, ",{e:?}");
                }
                None => out.push(','),
            }
        }
        out.push('\n');
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row() -> proto::EvaluationRow {
        proto::EvaluationRow {
            seq: 3,
            x: vec![0.1 + 0.2, -0.0],
            densities: vec![1.5, f64::NAN],
            band_energy: 1.25e-9,
            band_energies: None,
            value: f64::INFINITY,
            gradient: None,
            source: proto::EvaluationSource::Cache,
            worker: None,
            elapsed_s: 0.0,
            created_at: "2026-12-18T08:00:00.000000Z".into(),
            phase: proto::Phase::Polish,
            start: 1,
            step: 7,
        }
    }

    #[test]
    fn a_row_reads_back_to_its_bits() {
        let c = Columns {
            dimension: 2,
            stripes: true,
            stops: 0,
            passes: 0,
        };
        let header = c.header();
        assert_eq!(
            header,
            "seq,source,worker,elapsed_s,band_energy,value,x0,x1,d0,d1,created_at,phase,start,\
             step,L_Gamma_1,L_Gamma_2,L_Gamma_3,L_Gamma_4,L_Gamma_5,g0,g1\n"
        );
        let s = stripes();
        let bands = vec![(s[1], Some(2.0e-10 / 3.0)), (s[0], None)];
        let mut line = String::new();
        c.write_row(&mut line, &row(), &bands);
        let cells: Vec<&str> = line.trim_end().split(',').collect();
        assert_eq!(cells.len(), header.trim_end().split(',').count());
        assert_eq!(
            cells[6].parse::<f64>().map(f64::to_bits),
            Ok((0.1f64 + 0.2).to_bits())
        );
        assert_eq!(cells[7], "-0.0");
        assert_eq!(cells[9], "NaN");
        assert_eq!(cells[5], "inf");
        assert_eq!(
            &cells[10..14],
            &["2026-12-18T08:00:00.000000Z", "polish", "1", "7"]
        );
        // Stripe 1 not finite: empty; stripe 2 exact; 3-5 not asked: empty.
        assert_eq!(cells[14], "");
        assert_eq!(
            cells[15].parse::<f64>().map(f64::to_bits),
            Ok((2.0e-10f64 / 3.0).to_bits())
        );
        assert_eq!(&cells[16..19], &["", "", ""]);
        // No gradient: empty cells.
        assert_eq!(&cells[19..], &["", ""]);
        // A gradient: exact, -0.0 included.
        let mut with = row();
        with.gradient = Some(vec![-1.0 / 3.0, -0.0]);
        let mut line = String::new();
        c.write_row(&mut line, &with, &bands);
        let cells: Vec<&str> = line.trim_end().split(',').collect();
        assert_eq!(cells.len(), header.trim_end().split(',').count());
        assert_eq!(
            cells[19].parse::<f64>().map(f64::to_bits),
            Ok((-1.0f64 / 3.0).to_bits())
        );
        assert_eq!(cells[20], "-0.0");
    }

    /// A filter's rows end with their band energies, stop then pass, exact; a row without
    /// them (none stored) leaves the cells empty; the band job's columns before them are
    /// the same.
    #[test]
    fn a_filter_row_ends_with_its_band_energies() {
        let c = Columns {
            dimension: 2,
            stripes: false,
            stops: 1,
            passes: 2,
        };
        let header = c.header();
        assert!(
            header.ends_with(",g0,g1,L_stop0,L_pass0,L_pass1\n"),
            "{header}"
        );
        let plain = Columns {
            stops: 0,
            passes: 0,
            ..c
        };
        assert_eq!(
            header.strip_suffix(",L_stop0,L_pass0,L_pass1\n"),
            plain.header().strip_suffix('\n')
        );
        let mut r = row();
        let l = vec![1.0e-9 / 3.0, 2.5e-10, 7.0 / 3.0];
        r.band_energies = Some(l.clone());
        let mut line = String::new();
        c.write_row(&mut line, &r, &[]);
        let cells: Vec<&str> = line.trim_end().split(',').collect();
        assert_eq!(cells.len(), header.trim_end().split(',').count());
        let got: Vec<u64> = cells[cells.len() - 3..]
            .iter()
            .map(|c| c.parse::<f64>().map(f64::to_bits).expect("float"))
            .collect();
        assert_eq!(got, l.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        let mut line = String::new();
        c.write_row(&mut line, &row(), &[]);
        assert!(line.ends_with(",,,\n"), "{line}");
        let mut plain_line = String::new();
        plain.write_row(&mut plain_line, &r, &[]);
        assert_eq!(plain_line.split(',').count() + 3, cells.len());
    }
}
