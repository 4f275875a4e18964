//! Result files: profile and g(r) CSVs (written through [`crate::base::io`]).
//!
//! Every file is written to a temporary file in the destination directory and renamed
//! over the target, so a crash or a full disk never leaves a half-written result that a
//! later stage would read as complete.

use super::gr::Gr;
use super::profiles::Observables;
use crate::scene::Scene;
use std::path::Path;

/// Kept here for callers outside the library; the writes themselves are in the bottom
/// layer, shared by every stage that writes a file.
pub use crate::base::io::{
    atomic_write, nan_if_null, public, remove_stale_temps, shown, temp_file_in, write_json,
    OutputError,
};

/// Units of the profile columns, appended to their names (`z [sigma_A]`) so that the
/// file stays one header line and numbers, which plain CSV readers load as they are.
pub const Z_UNIT: &str = "sigma_A";
pub const N_UNIT: &str = "1/sigma_A^2";
pub const T_UNIT: &str = "m_A (A omega)^2";

/// What `profiles.csv` and `gr.csv` hold, for `summary.json` (the CSVs carry no comments).
pub fn csv_meta() -> serde_json::Value {
    serde_json::json!({
        "profiles.csv": {
            "columns": "z = bin centre; n_S = number density of species S; T_S = m<|v-u|^2>/2, u = mean velocity of S in the bin over the whole run; T_S_over_T_A = T_S/T_A (first species A); *_err = standard error; units in brackets after each name",
            "empty_bins": "T_S and T_S_err are NaN where S has fewer than 2 samples in the bin (with one, v - u is 0 by construction); a ratio is NaN where either temperature is; n_S = 0 there is a measured zero",
            "units": { "z": Z_UNIT, "n": N_UNIT, "T": T_UNIT, "ratio": "1" },
        },
        "gr.csv": {
            "columns": "r = bin centre [sigma_A]; g_S_U = pair correlation of species S and U (dimensionless), 0 in bins no pair reached",
        },
    })
}

/// A column name without its ` [unit]` suffix: `n_A [1/sigma_A^2]` → `n_A`. Readers look
/// columns up by this key, so files written before the units moved into the names
/// (bare names after `#` comment lines) read alike.
pub fn column_key(name: &str) -> &str {
    let n = name.trim();
    match n.find(" [") {
        Some(i) if n.ends_with(']') => &n[..i],
        _ => n,
    }
}

fn csv_bytes(path: &Path, rows: Vec<Vec<String>>) -> Result<Vec<u8>, OutputError> {
    let mut w = csv::Writer::from_writer(Vec::new());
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

/// Profiles, one row per bin (z = bin centre):
/// `z [sigma_A],n_A [1/sigma_A^2],n_A_err [1/sigma_A^2],T_A [m_A (A omega)^2],T_A_err …`,
/// then `T_B_over_T_A,T_B_over_T_A_err` for every species after the first. Temperatures
/// undefined for want of samples are written `NaN` (see [`csv_meta`]).
pub fn write_profiles_csv(
    path: &Path,
    obs: &Observables,
    scene: &Scene,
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
    let mut header = vec![format!("z [{Z_UNIT}]")];
    for n in &names {
        for (q, u) in [("n", N_UNIT), ("T", T_UNIT)] {
            header.push(format!("{q}_{n} [{u}]"));
            header.push(format!("{q}_{n}_err [{u}]"));
        }
    }
    for n in names.iter().skip(1) {
        header.push(format!("T_{n}_over_T_{}", names[0]));
        header.push(format!("T_{n}_over_T_{}_err", names[0]));
    }
    // The observables keep 0 ± 0 there (JSON has no NaN); the file says "undefined".
    let defined = |s: usize, b: usize| obs.samples.get(s).and_then(|c| c.get(b)) >= Some(&2);
    let pair = |e: &crate::observe::stats::Estimate, ok: bool| -> [String; 2] {
        if ok {
            [e.value.to_string(), e.stderr.to_string()]
        } else {
            ["NaN".into(), "NaN".into()]
        }
    };
    let mut rows = vec![header];
    for (b, z) in obs.z.iter().enumerate() {
        let mut r = vec![z.to_string()];
        for s in 0..names.len() {
            r.extend(pair(&obs.density[s][b], true));
            r.extend(pair(&obs.temperature[s][b], defined(s, b)));
        }
        for (k, col) in obs.temperature_ratio.iter().enumerate() {
            r.extend(pair(&col[b], defined(0, b) && defined(k + 1, b)));
        }
        rows.push(r);
    }
    atomic_write(path, &csv_bytes(path, rows)?)
}

/// g(r): `r [sigma_A],g_A_A,g_A_B,g_B_B,…` with r the bin centre.
pub fn write_gr_csv(path: &Path, gr: &Gr) -> Result<(), OutputError> {
    let name = |i: usize| gr.species.get(i).cloned().unwrap_or_else(|| i.to_string());
    let mut header = vec![format!("r [{Z_UNIT}]")];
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
    atomic_write(path, &csv_bytes(path, rows)?)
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
    fn profiles_csv_layout_and_values() {
        let (o, scene) = observables();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("profiles.csv");
        write_profiles_csv(&p, &o, &scene).unwrap();
        // A reader with default options: one header line, then numbers.
        let mut r = csv::Reader::from_path(&p).unwrap();
        let head: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        assert_eq!(
            head.join(","),
            "z [sigma_A],n_A [1/sigma_A^2],n_A_err [1/sigma_A^2],T_A [m_A (A omega)^2],\
             T_A_err [m_A (A omega)^2],n_B [1/sigma_A^2],n_B_err [1/sigma_A^2],\
             T_B [m_A (A omega)^2],T_B_err [m_A (A omega)^2],T_B_over_T_A,T_B_over_T_A_err"
        );
        let keys: Vec<&str> = head.iter().map(|h| column_key(h)).collect();
        assert_eq!(keys[..4], ["z", "n_A", "n_A_err", "T_A"]);
        let rows: Vec<Vec<f64>> = r
            .records()
            .map(|l| l.unwrap().iter().map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), o.n_bins());
        for (b, r) in rows.iter().enumerate() {
            assert_eq!(r.len(), 11);
            assert_eq!(r[0], o.z[b]);
            assert_eq!(r[5], o.density[1][b].value);
            for (s, col) in [(0, 3), (1, 7)] {
                if o.samples[s][b] >= 2 {
                    assert_eq!(r[col], o.temperature[s][b].value);
                } else {
                    assert!(r[col].is_nan() && r[col + 1].is_nan(), "bin {b}: {r:?}");
                }
            }
            let both = o.samples[0][b] >= 2 && o.samples[1][b] >= 2;
            assert_eq!(r[9].is_nan(), !both, "bin {b}");
            if both {
                assert_eq!(r[10], o.temperature_ratio[0][b].stderr);
            }
            assert!(r[1].is_finite() && r[2].is_finite());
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
    fn empty_bins_are_nan_not_zero() {
        let (mut o, scene) = observables();
        // Make the top bin empty for B and a one-sample bin for A.
        let top = o.n_bins() - 1;
        o.samples[1][top] = 0;
        o.samples[0][top] = 1;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("profiles.csv");
        write_profiles_csv(&p, &o, &scene).unwrap();
        let mut r = csv::Reader::from_path(&p).unwrap();
        let last = r.records().last().unwrap().unwrap();
        let v: Vec<f64> = last.iter().map(|x| x.parse().unwrap()).collect();
        assert!(v[3].is_nan() && v[4].is_nan() && v[7].is_nan() && v[8].is_nan());
        assert!(v[9].is_nan() && v[10].is_nan());
        assert_eq!(v[1], o.density[0][top].value);
        assert_eq!(column_key("T_B_err [m_A (A omega)^2]"), "T_B_err");
        assert_eq!(column_key("T_B_over_T_A"), "T_B_over_T_A");
        assert_eq!(column_key(" z "), "z");
    }

    #[test]
    fn gr_csv_and_json() {
        let (o, _) = observables();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("gr.csv");
        write_gr_csv(&p, o.gr()).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), "r [sigma_A],g_A_A,g_A_B,g_B_B");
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
