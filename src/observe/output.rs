//! Result files: profile and g(r) CSVs, JSON, and the atomic-write helper they share.
//!
//! Every file is written to a temporary file in the destination directory and renamed
//! over the target, so a crash or a full disk never leaves a half-written result that a
//! later stage would read as complete.

use super::gr::Gr;
use super::profiles::Observables;
use crate::scene::Scene;
use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// First line of every profile CSV: units and the temperature definition.
pub const PROFILE_HEADER_COMMENT: &str = "# z [sigma_A]; n [1/sigma_A^2]; \
T [m_A (A omega)^2] = m<|v-u|^2>/2, u = mean velocity of the species in the bin over the whole run";

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: cannot write: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {msg}")]
    Invalid { path: String, msg: String },
}

impl OutputError {
    pub fn io(path: &Path, source: std::io::Error) -> OutputError {
        OutputError::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

/// Write `bytes` to `path` atomically (temporary file in the same directory, fsync,
/// rename). The temporary file is removed if anything fails.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let err = |e| OutputError::io(path, e);
    let mut tmp = tempfile::NamedTempFile::new_in(dir).map_err(err)?;
    tmp.write_all(bytes).map_err(err)?;
    tmp.as_file().sync_all().map_err(err)?;
    public(tmp.as_file()).map_err(err)?;
    tmp.persist(path).map_err(|e| err(e.error))?;
    Ok(())
}

/// Results are for co-workers and web servers too: 0644, as a plain `create` under the
/// usual umask 022 gives (a temporary file is created 0600).
pub fn public(f: &std::fs::File) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        f.set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    Ok(())
}

/// Serialise `value` as pretty JSON, atomically.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), OutputError> {
    let mut s = serde_json::to_vec_pretty(value).map_err(|e| OutputError::Invalid {
        path: path.display().to_string(),
        msg: e.to_string(),
    })?;
    s.push(b'\n');
    atomic_write(path, &s)
}

fn csv_bytes(
    path: &Path,
    comment: Option<&str>,
    rows: Vec<Vec<String>>,
) -> Result<Vec<u8>, OutputError> {
    let mut out = Vec::new();
    if let Some(c) = comment {
        out.extend_from_slice(c.as_bytes());
        out.push(b'\n');
    }
    let mut w = csv::Writer::from_writer(out);
    for r in rows {
        w.write_record(&r).map_err(|e| OutputError::Invalid {
            path: path.display().to_string(),
            msg: e.to_string(),
        })?;
    }
    w.into_inner().map_err(|e| OutputError::Invalid {
        path: path.display().to_string(),
        msg: e.to_string(),
    })
}

/// Profiles, one row per bin (z = bin centre): `z,n_A,n_A_err,T_A,T_A_err,n_B,…`,
/// then `T_B_over_T_A,T_B_over_T_A_err,…` for every species after the first.
pub fn write_profiles_csv(
    path: &Path,
    obs: &Observables,
    scene: &Scene,
) -> Result<(), OutputError> {
    write_profiles_csv_with(path, obs, scene, None)
}

/// [`write_profiles_csv`] with a first comment line, e.g. the run's provenance.
pub fn write_profiles_csv_with(
    path: &Path,
    obs: &Observables,
    scene: &Scene,
    first_comment: Option<&str>,
) -> Result<(), OutputError> {
    let names: Vec<&str> = scene.species.iter().map(|s| s.name.as_str()).collect();
    if names != obs.species.iter().map(|s| s.as_str()).collect::<Vec<_>>() {
        return Err(OutputError::Invalid {
            path: path.display().to_string(),
            msg: format!(
                "observables have species {:?}, the scene {:?}",
                obs.species, names
            ),
        });
    }
    let mut header = vec!["z".to_string()];
    for n in &names {
        for q in ["n", "T"] {
            header.push(format!("{q}_{n}"));
            header.push(format!("{q}_{n}_err"));
        }
    }
    for n in names.iter().skip(1) {
        header.push(format!("T_{n}_over_T_{}", names[0]));
        header.push(format!("T_{n}_over_T_{}_err", names[0]));
    }
    let mut rows = vec![header];
    for (b, z) in obs.z.iter().enumerate() {
        let mut r = vec![z.to_string()];
        for s in 0..names.len() {
            for e in [obs.density[s][b], obs.temperature[s][b]] {
                r.push(e.value.to_string());
                r.push(e.stderr.to_string());
            }
        }
        for col in &obs.temperature_ratio {
            r.push(col[b].value.to_string());
            r.push(col[b].stderr.to_string());
        }
        rows.push(r);
    }
    let comment = match first_comment {
        Some(c) => format!("{c}\n{PROFILE_HEADER_COMMENT}"),
        None => PROFILE_HEADER_COMMENT.to_string(),
    };
    atomic_write(path, &csv_bytes(path, Some(&comment), rows)?)
}

/// g(r): `r,g_A_A,g_A_B,g_B_B,…` with r the bin centre.
pub fn write_gr_csv(path: &Path, gr: &Gr) -> Result<(), OutputError> {
    write_gr_csv_with(path, gr, None)
}

/// [`write_gr_csv`] with a first comment line, e.g. the run's provenance.
pub fn write_gr_csv_with(
    path: &Path,
    gr: &Gr,
    first_comment: Option<&str>,
) -> Result<(), OutputError> {
    let name = |i: usize| gr.species.get(i).cloned().unwrap_or_else(|| i.to_string());
    let mut header = vec!["r".to_string()];
    header.extend(
        gr.pairs
            .iter()
            .map(|&(i, j)| format!("g_{}_{}", name(i), name(j))),
    );
    let mut rows = vec![header];
    for (k, r) in gr.r.iter().enumerate() {
        let mut row = vec![r.to_string()];
        row.extend(
            gr.g.iter()
                .map(|g| g.get(k).copied().unwrap_or(0.0).to_string()),
        );
        rows.push(row);
    }
    atomic_write(path, &csv_bytes(path, first_comment, rows)?)
}

#[cfg(test)]
mod perm_tests {
    #[test]
    #[cfg(unix)]
    fn outputs_are_readable_by_others() {
        use std::os::unix::fs::PermissionsExt;
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("x.json");
        super::write_json(&p, &serde_json::json!({"a": 1})).unwrap();
        let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o644);
    }
}

#[cfg(test)]
mod tests {
    use super::super::testutil::{floor_scene, frame_with};
    use super::super::Observer;
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn observables() -> (Observables, Scene) {
        let scene = floor_scene(40, 8);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut obs = Observer::new(&scene, 30);
        for k in 0..30 {
            obs.add_frame(&frame_with(&scene, k as f64, &mut rng, |_, r| {
                r.gen::<f64>() * 6.0
            }))
            .unwrap();
        }
        (obs.finish(), scene)
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        atomic_write(&p, b"one").unwrap();
        atomic_write(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let bad = dir.path().join("missing-dir").join("b.txt");
        let e = atomic_write(&bad, b"x").unwrap_err();
        assert!(e.to_string().contains("missing-dir"), "{e}");
    }

    #[test]
    fn profiles_csv_layout_and_values() {
        let (o, scene) = observables();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("profiles.csv");
        write_profiles_csv(&p, &o, &scene).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), PROFILE_HEADER_COMMENT);
        assert_eq!(
            lines.next().unwrap(),
            "z,n_A,n_A_err,T_A,T_A_err,n_B,n_B_err,T_B,T_B_err,T_B_over_T_A,T_B_over_T_A_err"
        );
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), o.n_bins());
        for (b, r) in rows.iter().enumerate() {
            assert_eq!(r.len(), 11);
            assert!(r.iter().all(|v| v.is_finite()));
            assert_eq!(r[0], o.z[b]);
            assert_eq!(r[5], o.density[1][b].value);
            assert_eq!(r[10], o.temperature_ratio[0][b].stderr);
        }
        // Density integral recovered from the file.
        let n_a: f64 = rows.iter().map(|r| r[1] * 0.5 * 20.0).sum();
        assert!((n_a - 40.0).abs() < 1e-9);
        let other = floor_scene(40, 8);
        let mut renamed = other.clone();
        renamed.species[1].name = "C".into();
        assert!(matches!(
            write_profiles_csv(&p, &o, &renamed),
            Err(OutputError::Invalid { .. })
        ));
    }

    #[test]
    fn gr_csv_and_json() {
        let (o, _) = observables();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("gr.csv");
        write_gr_csv(&p, o.gr()).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), "r,g_A_A,g_A_B,g_B_B");
        assert_eq!(lines.count(), o.gr.r.len());
        let j = dir.path().join("obs.json");
        write_json(&j, &o).unwrap();
        let back: Observables =
            serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
        // serde_json's default float parser may differ in the last ulp.
        assert_eq!(
            (back.n_frames, back.n_bins(), &back.gr.pairs),
            (o.n_frames, o.n_bins(), &o.gr.pairs)
        );
        let (a, b) = (back.delta().unwrap(), o.delta().unwrap());
        assert!((a.value - b.value).abs() <= 1e-15 && (a.stderr - b.stderr).abs() <= 1e-15);
    }
}

/// Deserialize an `f64` that JSON wrote as `null` (serde_json writes NaN so) back to NaN:
/// `#[serde(deserialize_with = "crate::observe::output::nan_if_null")]`.
pub fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}
