//! LAMMPS dump text format: a writer (so OVITO opens EDMD trajectories) and a strict
//! parser for `dump custom` files written by LAMMPS or LIGGGHTS.
//!
//! The 2D scene maps onto LAMMPS as x → x, z (height) → y, with a thin z slab. The
//! parser finds columns by their header names, so extra columns (z, vz, radius, …) and
//! any column order are fine; LIGGGHTS's trailing spaces are ignored. Every error names
//! the file and the 1-based line.

use super::output::{atomic_write, OutputError};
use super::Frame;
use crate::scene::{Scene, Top};
use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::Path;

/// Box written into each frame header.
#[derive(Clone, Debug, PartialEq)]
pub struct DumpBox {
    pub x: (f64, f64),
    pub y: (f64, f64),
    pub z: (f64, f64),
    /// LAMMPS boundary flags, e.g. `pp fm pp`.
    pub flags: String,
}

impl DumpBox {
    /// Box of a scene for one frame: periodic in x; y from the floor's lowest point −A
    /// to the ceiling, or shrink-wrapped (`fm`) above the highest disk for an open top;
    /// a slab of one largest diameter in z.
    pub fn for_scene(scene: &Scene, f: &Frame) -> DumpBox {
        let d = scene.max_diameter();
        let a = scene.floor.as_ref().map_or(0.0, |fl| fl.amplitude);
        let (y, flags) = match scene.top {
            Top::Periodic { height } => ((0.0, height), "pp pp pp"),
            Top::Wall { height } => ((-a, height), "pp ff pp"),
            Top::Open => {
                let top = f.z.iter().cloned().fold(-a, f64::max) + d;
                ((-a, top), "pp fm pp")
            }
        };
        DumpBox {
            x: (0.0, scene.width),
            y,
            z: (-0.5 * d, 0.5 * d),
            flags: flags.into(),
        }
    }
}

/// A number with 9 significant digits, `%g` style (trailing zeros trimmed).
pub fn fmt_g9(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v == 0.0 { "0".into() } else { format!("{v}") };
    }
    let e = v.abs().log10().floor() as i32;
    let trim = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if (-5..9).contains(&e) {
        trim(format!("{:.*}", (8 - e).max(0) as usize, v))
    } else {
        let s = format!("{v:.8e}");
        let (m, ex) = s.split_once('e').unwrap_or((&s, "0"));
        format!("{}e{}", trim(m.to_string()), ex)
    }
}

/// Streams frames in LAMMPS dump text format.
pub struct DumpWriter<W: Write> {
    w: W,
    /// Radius of each species, for the `radius` column (OVITO sizes disks by it).
    radii: Vec<f64>,
}

impl<W: Write> DumpWriter<W> {
    pub fn new(w: W, scene: &Scene) -> DumpWriter<W> {
        DumpWriter {
            w,
            radii: scene.species.iter().map(|s| 0.5 * s.diameter).collect(),
        }
    }

    /// One frame: `ITEM: TIME` (simulated time, as `dump_modify time yes` writes it),
    /// TIMESTEP (`timestep`: the sample index in the EDMD's dumps, see [`dump_meta`]),
    /// NUMBER OF ATOMS, BOX BOUNDS, then `id type x y vx vy radius` with 1-based ids and
    /// types (type k = the scene's k-th species).
    pub fn write_frame(&mut self, timestep: u64, f: &Frame, bx: &DumpBox) -> std::io::Result<()> {
        let w = &mut self.w;
        writeln!(w, "ITEM: TIME\n{}", fmt_g9(f.t))?;
        writeln!(w, "ITEM: TIMESTEP\n{timestep}")?;
        writeln!(w, "ITEM: NUMBER OF ATOMS\n{}", f.len())?;
        writeln!(w, "ITEM: BOX BOUNDS {}", bx.flags)?;
        for (lo, hi) in [bx.x, bx.y, bx.z] {
            writeln!(w, "{} {}", fmt_g9(lo), fmt_g9(hi))?;
        }
        writeln!(w, "ITEM: ATOMS id type x y vx vy radius")?;
        for k in 0..f.len() {
            let s = f.species[k] as usize;
            writeln!(
                w,
                "{} {} {} {} {} {} {}",
                k + 1,
                s + 1,
                fmt_g9(f.x[k]),
                fmt_g9(f.z[k]),
                fmt_g9(f.vx[k]),
                fmt_g9(f.vz[k]),
                fmt_g9(self.radii.get(s).copied().unwrap_or(f64::NAN))
            )?;
        }
        Ok(())
    }

    pub fn into_inner(self) -> W {
        self.w
    }
}

/// What a dump written by [`DumpWriter`] holds, for `summary.json`: the dump format has
/// no place for comments, and LAMMPS-format readers refuse unknown text in its items.
pub fn dump_meta(scene: &Scene, file: &str, every: usize) -> serde_json::Value {
    let types: serde_json::Map<String, serde_json::Value> = scene
        .species
        .iter()
        .enumerate()
        .map(|(k, s)| ((k + 1).to_string(), serde_json::json!(s.name)))
        .collect();
    serde_json::json!({
        "file": file,
        "every": every,
        "timestep": format!("TIMESTEP = sample index k (every {every}-th sample written); ITEM: TIME = simulated time t, in the scene's time unit"),
        "columns": "id type x y vx vy radius: x horizontal, y = height z of the scene, radius = d/2 of the disk's species [sigma_A]",
        "types": types,
    })
}

/// Write frames to `path` atomically; timestep = frame index.
pub fn write_dump(path: &Path, frames: &[Frame], scene: &Scene) -> Result<(), OutputError> {
    let mut dw = DumpWriter::new(Vec::new(), scene);
    for (k, f) in frames.iter().enumerate() {
        dw.write_frame(k as u64, f, &DumpBox::for_scene(scene, f))
            .map_err(|e| OutputError::io(path, e))?;
    }
    atomic_write(path, &dw.into_inner())
}

/// How to turn dump columns into scene coordinates.
#[derive(Clone, Debug, Default)]
pub struct ParseOptions {
    /// Subtracted from y to give the scene height z (e.g. where the deck put the floor).
    pub z_offset: f64,
    /// LAMMPS type → species index. Without it, species = type − 1.
    pub type_map: Option<BTreeMap<i64, u8>>,
    /// Number of species; types mapping past it are refused.
    pub n_species: Option<usize>,
    /// Atoms each frame must hold.
    pub n_atoms: Option<usize>,
    /// Time per timestep: t = timestep · dt when the dump has no `ITEM: TIME`
    /// (without either, t = timestep).
    pub dt: Option<f64>,
}

/// Parsed frames (atoms sorted by id) and their timesteps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dump {
    pub frames: Vec<Frame>,
    pub timesteps: Vec<u64>,
}

#[derive(Debug, thiserror::Error)]
pub enum DumpError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: no frames")]
    Empty { file: String },
    #[error("{file}:{line}: file ends early, expected {expected}")]
    Truncated {
        file: String,
        line: usize,
        expected: String,
    },
    #[error("{file}:{line}: frame has {got} atoms, expected {expected}")]
    AtomCount {
        file: String,
        line: usize,
        expected: usize,
        got: usize,
    },
    #[error("{file}:{line}: more atom lines than NUMBER OF ATOMS ({expected})")]
    ExtraAtoms {
        file: String,
        line: usize,
        expected: usize,
    },
    #[error("{file}:{line}: column `{column}` is not finite (`{field}`)")]
    NonFinite {
        file: String,
        line: usize,
        column: String,
        field: String,
    },
    #[error("{file}:{line}: atom type {atom_type} has no species")]
    UnknownType {
        file: String,
        line: usize,
        atom_type: i64,
    },
    #[error("{file}:{line}: ATOMS header lacks column `{column}`")]
    MissingColumn {
        file: String,
        line: usize,
        column: &'static str,
    },
    #[error("{file}:{line}: column `{column}`: `{field}` is not a number")]
    NotNumber {
        file: String,
        line: usize,
        column: String,
        field: String,
    },
    #[error("{file}:{line}: {got} fields, the ATOMS header names {expected}")]
    FieldCount {
        file: String,
        line: usize,
        expected: usize,
        got: usize,
    },
    #[error("{file}:{line}: atom id {id} appears twice in one frame")]
    DuplicateId { file: String, line: usize, id: i64 },
    #[error("{file}:{line}: {msg}")]
    Syntax {
        file: String,
        line: usize,
        msg: String,
    },
}

impl DumpError {
    /// Line the error refers to (None for I/O errors and empty files).
    pub fn line(&self) -> Option<usize> {
        use DumpError::*;
        match self {
            Io { .. } | Empty { .. } => None,
            Truncated { line, .. }
            | AtomCount { line, .. }
            | ExtraAtoms { line, .. }
            | NonFinite { line, .. }
            | UnknownType { line, .. }
            | MissingColumn { line, .. }
            | NotNumber { line, .. }
            | FieldCount { line, .. }
            | DuplicateId { line, .. }
            | Syntax { line, .. } => Some(*line),
        }
    }
}

/// Parse a dump file.
pub fn parse_dump(path: &Path, opts: &ParseOptions) -> Result<Dump, DumpError> {
    let file = path.display().to_string();
    let f = std::fs::File::open(path).map_err(|e| DumpError::Io {
        file: file.clone(),
        source: e,
    })?;
    parse_dump_reader(std::io::BufReader::new(f), &file, opts)
}

/// Parse dump text; `file` names the source in errors.
pub fn parse_dump_str(text: &str, file: &str, opts: &ParseOptions) -> Result<Dump, DumpError> {
    parse_dump_reader(text.as_bytes(), file, opts)
}

/// Line source that skips blank lines and remembers the 1-based line number.
struct Lines<'a, R: BufRead> {
    r: R,
    file: &'a str,
    line: usize,
    buf: String,
}

impl<'a, R: BufRead> Lines<'a, R> {
    /// Move to the next non-blank line; false at end of file.
    fn advance(&mut self) -> Result<bool, DumpError> {
        loop {
            self.buf.clear();
            let n = self.r.read_line(&mut self.buf).map_err(|e| DumpError::Io {
                file: self.file.to_string(),
                source: e,
            })?;
            if n == 0 {
                return Ok(false);
            }
            self.line += 1;
            if !self.buf.trim().is_empty() {
                return Ok(true);
            }
        }
    }
    /// The current line, trimmed.
    fn text(&self) -> &str {
        self.buf.trim()
    }
    /// Next non-blank line (trimmed), or None at end of file.
    fn next(&mut self) -> Result<Option<&str>, DumpError> {
        Ok(if self.advance()? {
            Some(self.text())
        } else {
            None
        })
    }
    /// Next line, or a Truncated error naming what was expected.
    fn need(&mut self, expected: &str) -> Result<String, DumpError> {
        let line = self.line;
        match self.next()? {
            Some(s) => Ok(s.to_string()),
            None => Err(DumpError::Truncated {
                file: self.file.to_string(),
                line: line + 1,
                expected: expected.to_string(),
            }),
        }
    }
    fn syntax(&self, msg: String) -> DumpError {
        DumpError::Syntax {
            file: self.file.to_string(),
            line: self.line,
            msg,
        }
    }
    fn number(&self, column: &str, field: &str) -> Result<f64, DumpError> {
        match field.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.non_finite(column, field)),
            Err(_) => {
                let l = field.to_ascii_lowercase();
                if l.contains("nan") || l.contains("inf") {
                    Err(self.non_finite(column, field))
                } else {
                    Err(DumpError::NotNumber {
                        file: self.file.to_string(),
                        line: self.line,
                        column: column.to_string(),
                        field: field.to_string(),
                    })
                }
            }
        }
    }
    fn integer(&self, column: &str, field: &str) -> Result<i64, DumpError> {
        if let Ok(v) = field.parse::<i64>() {
            return Ok(v);
        }
        let v = self.number(column, field)?;
        if v.fract() == 0.0 && v.abs() < 9.0e15 {
            Ok(v as i64)
        } else {
            Err(DumpError::NotNumber {
                file: self.file.to_string(),
                line: self.line,
                column: column.to_string(),
                field: field.to_string(),
            })
        }
    }
    fn non_finite(&self, column: &str, field: &str) -> DumpError {
        DumpError::NonFinite {
            file: self.file.to_string(),
            line: self.line,
            column: column.to_string(),
            field: field.to_string(),
        }
    }
}

/// Where the needed quantities sit among the ATOMS columns.
struct Columns {
    n: usize,
    id: usize,
    ty: usize,
    x: (usize, bool),
    y: (usize, bool),
    vx: usize,
    vy: usize,
}

fn columns<R: BufRead>(names: &[&str], lines: &Lines<R>) -> Result<Columns, DumpError> {
    let find = |cands: &[&'static str]| -> Result<(usize, bool), DumpError> {
        for c in cands {
            if let Some(i) = names.iter().position(|n| n == c) {
                return Ok((i, c.ends_with('s')));
            }
        }
        Err(DumpError::MissingColumn {
            file: lines.file.to_string(),
            line: lines.line,
            column: cands[0],
        })
    };
    Ok(Columns {
        n: names.len(),
        id: find(&["id"])?.0,
        ty: find(&["type"])?.0,
        x: find(&["x", "xu", "xs"])?,
        y: find(&["y", "yu", "ys"])?,
        vx: find(&["vx"])?.0,
        vy: find(&["vy"])?.0,
    })
}

/// Parse dump text from any buffered reader.
pub fn parse_dump_reader<R: BufRead>(
    r: R,
    file: &str,
    opts: &ParseOptions,
) -> Result<Dump, DumpError> {
    let mut lines = Lines {
        r,
        file,
        line: 0,
        buf: String::new(),
    };
    let mut dump = Dump::default();
    let mut prev_atoms: Option<usize> = None;
    loop {
        // Frame header: optional TIME/UNITS items, then TIMESTEP.
        let mut time: Option<f64> = None;
        let timestep: u64 = loop {
            let Some(l) = lines.next()? else {
                if dump.frames.is_empty() {
                    return Err(DumpError::Empty {
                        file: file.to_string(),
                    });
                }
                return Ok(dump);
            };
            let l = l.to_string();
            match l.strip_prefix("ITEM:").map(str::trim) {
                Some("TIMESTEP") => {
                    let v = lines.need("a timestep")?;
                    break lines.integer("TIMESTEP", &v).and_then(|t| {
                        u64::try_from(t).map_err(|_| lines.syntax(format!("negative timestep {t}")))
                    })?;
                }
                Some("TIME") => {
                    let v = lines.need("a time")?;
                    time = Some(lines.number("TIME", &v)?);
                }
                Some("UNITS") => {
                    lines.need("a unit style")?;
                }
                Some(other) => {
                    return Err(
                        lines.syntax(format!("expected `ITEM: TIMESTEP`, found `ITEM: {other}`"))
                    )
                }
                None => {
                    return Err(match prev_atoms {
                        Some(n) => DumpError::ExtraAtoms {
                            file: file.to_string(),
                            line: lines.line,
                            expected: n,
                        },
                        None => lines.syntax(format!("expected `ITEM: TIMESTEP`, found `{l}`")),
                    })
                }
            }
        };

        let l = lines.need("`ITEM: NUMBER OF ATOMS`")?;
        if l.strip_prefix("ITEM:").map(str::trim) != Some("NUMBER OF ATOMS") {
            return Err(lines.syntax(format!("expected `ITEM: NUMBER OF ATOMS`, found `{l}`")));
        }
        let v = lines.need("the number of atoms")?;
        let n = lines.integer("NUMBER OF ATOMS", &v)?;
        let n = usize::try_from(n).map_err(|_| lines.syntax(format!("negative atom count {n}")))?;
        if let Some(e) = opts.n_atoms {
            if n != e {
                return Err(DumpError::AtomCount {
                    file: file.to_string(),
                    line: lines.line,
                    expected: e,
                    got: n,
                });
            }
        }

        let l = lines.need("`ITEM: BOX BOUNDS`")?;
        if !l.starts_with("ITEM: BOX BOUNDS") {
            return Err(lines.syntax(format!("expected `ITEM: BOX BOUNDS`, found `{l}`")));
        }
        let bounds = read_bounds(&mut lines)?;

        let l = lines.need("`ITEM: ATOMS`")?;
        let Some(names) = l.strip_prefix("ITEM: ATOMS") else {
            return Err(lines.syntax(format!("expected `ITEM: ATOMS`, found `{l}`")));
        };
        let names: Vec<&str> = names.split_whitespace().collect();
        let cols = columns(&names, &lines)?;
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();

        let mut atoms = read_atoms(&mut lines, n, &cols, &names, &bounds, opts)?;
        // Dumps are in processor order unless `dump_modify sort id`; sort so a disk keeps
        // its index from frame to frame.
        atoms.sort_by_key(|a| a.0);
        if let Some(w) = atoms.windows(2).find(|w| w[0].0 == w[1].0) {
            return Err(DumpError::DuplicateId {
                file: file.to_string(),
                line: w[0].6.max(w[1].6),
                id: w[0].0,
            });
        }
        let t = time.unwrap_or(match opts.dt {
            Some(dt) => timestep as f64 * dt,
            None => timestep as f64,
        });
        let mut fr = Frame {
            t,
            ..Frame::default()
        };
        for a in &atoms {
            fr.species.push(a.1);
            fr.x.push(a.2);
            fr.z.push(a.3);
            fr.vx.push(a.4);
            fr.vz.push(a.5);
        }
        dump.frames.push(fr);
        dump.timesteps.push(timestep);
        prev_atoms = Some(n);
    }
}

/// The three lines of box bounds (lo, hi) after `ITEM: BOX BOUNDS`.
fn read_bounds<R: BufRead>(lines: &mut Lines<R>) -> Result<[(f64, f64); 3], DumpError> {
    let mut bounds = [(0.0, 0.0); 3];
    for b in bounds.iter_mut() {
        let l = lines.need("a box bounds line")?;
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() < 2 {
            return Err(lines.syntax(format!("box bounds line `{l}` needs two numbers")));
        }
        *b = (
            lines.number("BOX BOUNDS", f[0])?,
            lines.number("BOX BOUNDS", f[1])?,
        );
    }

    Ok(bounds)
}

/// One atom line: id, species, x, z, vx, vz and its line number.
type Atom = (i64, u8, f64, f64, f64, f64, usize);

/// The `n` atom lines of a frame, in file order.
fn read_atoms<R: BufRead>(
    lines: &mut Lines<R>,
    n: usize,
    cols: &Columns,
    names: &[String],
    bounds: &[(f64, f64); 3],
    opts: &ParseOptions,
) -> Result<Vec<Atom>, DumpError> {
    let file = lines.file;
    // The count comes from the file: reserve for it only up to a sane bound, so that a
    // corrupt count fails as a short frame instead of aborting the allocation.
    let mut atoms: Vec<Atom> = Vec::with_capacity(n.min(1 << 20));
    for got in 0..n {
        if !lines.advance()? {
            return Err(DumpError::Truncated {
                file: file.to_string(),
                line: lines.line + 1,
                expected: format!("{n} atom lines, got {got}"),
            });
        }
        let l = lines.text();
        if l.starts_with("ITEM:") {
            return Err(DumpError::AtomCount {
                file: file.to_string(),
                line: lines.line,
                expected: n,
                got,
            });
        }
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() != cols.n {
            return Err(DumpError::FieldCount {
                file: file.to_string(),
                line: lines.line,
                expected: cols.n,
                got: f.len(),
            });
        }
        let id = lines.integer("id", f[cols.id])?;
        let ty = lines.integer("type", f[cols.ty])?;
        let species = match &opts.type_map {
            Some(m) => m.get(&ty).copied(),
            None => u8::try_from(ty - 1).ok(),
        }
        .filter(|&s| opts.n_species.is_none_or(|ns| (s as usize) < ns));
        let Some(species) = species else {
            return Err(DumpError::UnknownType {
                file: file.to_string(),
                line: lines.line,
                atom_type: ty,
            });
        };
        let coord = |(i, scaled): (usize, bool), (lo, hi): (f64, f64)| {
            lines
                .number(&names[i], f[i])
                .map(|v| if scaled { lo + v * (hi - lo) } else { v })
        };
        let x = coord(cols.x, bounds[0])?;
        let y = coord(cols.y, bounds[1])? - opts.z_offset;
        let vx = lines.number("vx", f[cols.vx])?;
        let vy = lines.number("vy", f[cols.vy])?;
        atoms.push((id, species, x, y, vx, vy, lines.line));
    }
    Ok(atoms)
}

#[cfg(test)]
mod tests {
    use super::super::testutil::{floor_scene, frame_with};
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const LIGGGHTS: &str = "ITEM: TIMESTEP \n1000 \nITEM: NUMBER OF ATOMS \n3 \nITEM: BOX BOUNDS pp pp ff \n0.0000000000000000e+00 2.0000000000000000e+01 \n-1.0000000000000000e-01 3.0000000000000000e+01 \n-5.0000000000000000e-01 5.0000000000000000e-01 \nITEM: ATOMS id type x y z vx vy vz radius \n3 2 1.5 2.5 0 0.1 -0.2 0 0.5 \n1 1 4.25 0.6 0 1e-3 2E-3 0 0.5 \n2 1 19.9 10.1 0 -1 1 0 0.5 \n\n";

    fn opts() -> ParseOptions {
        ParseOptions {
            n_species: Some(2),
            ..ParseOptions::default()
        }
    }

    fn err(text: &str, o: &ParseOptions) -> DumpError {
        parse_dump_str(text, "d.txt", o).expect_err("must fail")
    }

    /// A valid two-frame LAMMPS dump with `n` atoms per frame.
    fn lammps(n: usize) -> String {
        let mut s = String::new();
        for ts in [0, 100] {
            s += &format!(
                "ITEM: TIMESTEP\n{ts}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp fm pp\n0 10\n0 5\n-0.5 0.5\nITEM: ATOMS id type x y vx vy\n"
            );
            for k in 0..n {
                s += &format!("{} 1 {}.5 1.0 0.1 0.2\n", k + 1, k);
            }
        }
        s
    }

    #[test]
    fn liggghts_with_trailing_spaces_and_extra_columns() {
        let o = ParseOptions {
            z_offset: -0.5,
            dt: Some(1e-4),
            ..opts()
        };
        let d = parse_dump_str(LIGGGHTS, "l.dump", &o).unwrap();
        assert_eq!(d.timesteps, vec![1000]);
        let f = &d.frames[0];
        assert!((f.t - 0.1).abs() < 1e-15);
        // Sorted by id: ids 1, 2, 3.
        assert_eq!(f.species, vec![0, 0, 1]);
        assert_eq!(f.x, vec![4.25, 19.9, 1.5]);
        assert_eq!(f.z, vec![1.1, 10.6, 3.0]);
        assert_eq!(f.vx, vec![1e-3, -1.0, 0.1]);
        assert_eq!(f.vz, vec![2e-3, 1.0, -0.2]);
    }

    #[test]
    fn type_map_and_scaled_coordinates() {
        let text = "ITEM: TIMESTEP\n5\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp pp\n-10 10\n0 4\n-1 1\nITEM: ATOMS vy vx ys xs type id\n1 2 0.5 0.25 7 2\n3 4 0.25 0.5 9 1\n";
        let map: BTreeMap<i64, u8> = [(7, 1), (9, 0)].into_iter().collect();
        let o = ParseOptions {
            type_map: Some(map),
            ..opts()
        };
        let d = parse_dump_str(text, "s.dump", &o).unwrap();
        let f = &d.frames[0];
        assert_eq!(f.t, 5.0);
        assert_eq!(f.species, vec![0, 1]);
        assert_eq!(f.x, vec![0.0, -5.0]);
        assert_eq!(f.z, vec![1.0, 2.0]);
        assert_eq!((f.vx[0], f.vz[0]), (4.0, 3.0));
    }

    #[test]
    fn round_trip() {
        let scene = floor_scene(30, 6);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let frames: Vec<Frame> = (0..3)
            .map(|k| {
                frame_with(&scene, 0.5 * k as f64 + 1e-7, &mut rng, |_, r| {
                    r.gen::<f64>() * 10.0 - 0.05
                })
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("traj.dump");
        write_dump(&path, &frames, &scene).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("ITEM: TIME\n1e-7\nITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n36\nITEM: BOX BOUNDS pp fm pp\n0 20\n-0.1 "));
        assert!(text.contains("ITEM: ATOMS id type x y vx vy radius\n1 1 "));
        let d = parse_dump(&path, &opts()).unwrap();
        assert_eq!(d.timesteps, vec![0, 1, 2]);
        for (a, b) in frames.iter().zip(&d.frames) {
            assert_eq!(a.species, b.species);
            assert!((a.t - b.t).abs() <= 1e-8 * a.t.abs());
            for (u, v) in [(&a.x, &b.x), (&a.z, &b.z), (&a.vx, &b.vx), (&a.vz, &b.vz)] {
                for (p, q) in u.iter().zip(v) {
                    assert!((p - q).abs() <= 5e-9 * p.abs().max(1e-300), "{p} vs {q}");
                }
            }
        }
    }

    #[test]
    fn size_mixture_dump_carries_per_disk_radius() {
        let mut scene = floor_scene(6, 4);
        scene.species[1].diameter = 2.5;
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let f = frame_with(&scene, 1.0, &mut rng, |_, r| r.gen::<f64>() * 5.0);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mix.dump");
        write_dump(&path, std::slice::from_ref(&f), &scene).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines().skip_while(|l| !l.starts_with("ITEM: ATOMS"));
        let head: Vec<&str> = lines.next().unwrap().split_whitespace().skip(2).collect();
        let (ty, rad) = (
            head.iter().position(|&c| c == "type").unwrap(),
            head.iter().position(|&c| c == "radius").unwrap(),
        );
        let mut seen = std::collections::BTreeSet::new();
        for (k, l) in lines.enumerate() {
            let v: Vec<&str> = l.split_whitespace().collect();
            let want = 0.5 * scene.species[f.species[k] as usize].diameter;
            assert_eq!(v[ty], (f.species[k] + 1).to_string());
            assert_eq!(v[rad].parse::<f64>().unwrap(), want, "{l}");
            seen.insert(v[rad].to_string());
        }
        assert_eq!(seen.len(), 2, "both sizes appear: {seen:?}");
        // Still read by the parser (extra columns are fine).
        assert_eq!(
            parse_dump(&path, &opts()).unwrap().frames[0].species,
            f.species
        );
        let m = dump_meta(&scene, "mix.dump", 1);
        assert_eq!(m["types"]["2"], scene.species[1].name.as_str());
    }

    #[test]
    fn g9_format() {
        assert_eq!(fmt_g9(0.0), "0");
        assert_eq!(fmt_g9(1.0), "1");
        assert_eq!(fmt_g9(-0.1), "-0.1");
        assert_eq!(fmt_g9(123456789.4), "123456789");
        assert_eq!(fmt_g9(1.0 / 3.0), "0.333333333");
        assert_eq!(fmt_g9(2.5e-7), "2.5e-7");
        assert_eq!(fmt_g9(-6.02214076e23), "-6.02214076e23");
        assert_eq!(fmt_g9(1.0e9), "1e9");
        for v in [1.0 / 7.0, 98765.4321e-3, 3.3e-12, 7.7e12] {
            let p: f64 = fmt_g9(v).parse().unwrap();
            assert!((p - v).abs() <= 5e-9 * v.abs());
        }
    }

    #[test]
    fn truncated_frame() {
        let t = lammps(3);
        let cut = &t[..t.rfind("3 1").unwrap()];
        let e = err(cut, &opts());
        assert!(matches!(e, DumpError::Truncated { line: 24, .. }), "{e}");
        assert!(e.to_string().starts_with("d.txt:24:"), "{e}");
        let e = err("ITEM: TIMESTEP\n5\nITEM: NUMBER OF ATOMS\n", &opts());
        assert!(matches!(e, DumpError::Truncated { line: 4, .. }), "{e}");
    }

    #[test]
    fn wrong_atom_count() {
        let t = lammps(3).replacen("NUMBER OF ATOMS\n3", "NUMBER OF ATOMS\n4", 1);
        let e = err(&t, &opts());
        assert!(
            matches!(
                e,
                DumpError::AtomCount {
                    line: 13,
                    expected: 4,
                    got: 3,
                    ..
                }
            ),
            "{e}"
        );
        let t = lammps(3).replacen("NUMBER OF ATOMS\n3", "NUMBER OF ATOMS\n2", 1);
        assert!(matches!(
            err(&t, &opts()),
            DumpError::ExtraAtoms {
                line: 12,
                expected: 2,
                ..
            }
        ));
        let o = ParseOptions {
            n_atoms: Some(5),
            ..opts()
        };
        assert!(matches!(
            err(&lammps(3), &o),
            DumpError::AtomCount {
                line: 4,
                expected: 5,
                got: 3,
                ..
            }
        ));
    }

    #[test]
    fn non_finite_values() {
        for bad in ["nan", "-nan", "inf", "-inf", "NaN", "1e999"] {
            let t = lammps(2).replacen("0.5 1.0 0.1", &format!("0.5 1.0 {bad}"), 1);
            let e = err(&t, &opts());
            assert!(
                matches!(&e, DumpError::NonFinite { line: 10, column, .. } if column == "vx"),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn unknown_type() {
        let t = lammps(2).replacen("2 1 1.5", "2 3 1.5", 1);
        assert!(matches!(
            err(&t, &opts()),
            DumpError::UnknownType {
                line: 11,
                atom_type: 3,
                ..
            }
        ));
        let t = lammps(2).replacen("2 1 1.5", "2 0 1.5", 1);
        assert!(matches!(
            err(&t, &opts()),
            DumpError::UnknownType { atom_type: 0, .. }
        ));
        let o = ParseOptions {
            type_map: Some([(2, 0)].into_iter().collect()),
            ..opts()
        };
        assert!(matches!(
            err(&lammps(2), &o),
            DumpError::UnknownType {
                line: 10,
                atom_type: 1,
                ..
            }
        ));
        // Issue 18: types wrapped modulo 256 (type 257 read as type 1), even with no
        // species count to check against.
        let t = lammps(2).replacen("2 1 1.5", "2 257 1.5", 1);
        let o = ParseOptions {
            n_species: None,
            ..opts()
        };
        assert!(matches!(
            err(&t, &o),
            DumpError::UnknownType { atom_type: 257, .. }
        ));
    }

    #[test]
    fn missing_column() {
        let t = lammps(2).replace("id type x y vx vy", "id type x y vx vz");
        assert!(matches!(
            err(&t, &opts()),
            DumpError::MissingColumn {
                line: 9,
                column: "vy",
                ..
            }
        ));
        let t = lammps(2).replace("id type x y vx vy", "id type x z vx vy");
        assert!(matches!(
            err(&t, &opts()),
            DumpError::MissingColumn { column: "y", .. }
        ));
    }

    #[test]
    fn non_numeric_and_malformed_fields() {
        let t = lammps(2).replacen("1 1 0.5 1.0", "1 1 0.5 abc", 1);
        let e = err(&t, &opts());
        assert!(
            matches!(&e, DumpError::NotNumber { line: 10, column, field, .. } if column == "y" && field == "abc"),
            "{e}"
        );
        let t = lammps(2).replacen("1 1 0.5", "1 1.5 0.5", 1);
        assert!(matches!(
            err(&t, &opts()),
            DumpError::NotNumber { line: 10, .. }
        ));
        let t = lammps(2).replacen("1 1 0.5 1.0 0.1 0.2", "1 1 0.5 1.0 0.1", 1);
        assert!(matches!(
            err(&t, &opts()),
            DumpError::FieldCount {
                line: 10,
                expected: 6,
                got: 5,
                ..
            }
        ));
        let t = lammps(2).replacen("2 1 1.5", "1 1 1.5", 1);
        assert!(matches!(
            err(&t, &opts()),
            DumpError::DuplicateId {
                line: 11,
                id: 1,
                ..
            }
        ));
        let t = lammps(2).replacen("ITEM: TIMESTEP", "ITEM: TIMESTOP", 1);
        assert!(matches!(
            err(&t, &opts()),
            DumpError::Syntax { line: 1, .. }
        ));
        assert!(matches!(err("", &opts()), DumpError::Empty { .. }));
        assert!(matches!(err("\n \n", &opts()), DumpError::Empty { .. }));
        let e = parse_dump(Path::new("/nonexistent/x.dump"), &opts()).unwrap_err();
        assert!(matches!(e, DumpError::Io { .. }) && e.line().is_none());
    }

    #[test]
    fn lammps_time_item_and_units() {
        let t = format!("ITEM: UNITS\nlj\nITEM: TIME\n0.25\n{}", lammps(1));
        let d = parse_dump_str(&t, "u.dump", &opts()).unwrap();
        assert_eq!(d.frames.len(), 2);
        assert_eq!(d.frames[0].t, 0.25);
        assert_eq!(d.frames[1].t, 100.0);
    }
}
