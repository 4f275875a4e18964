//! Files written whole or not at all, and the JSON conventions every reader shares.
//!
//! Every file is written to a temporary file in the destination directory and renamed
//! over the target, so a crash or a full disk never leaves a half-written result that a
//! later stage would read as complete.

use serde::Serialize;
use std::io::Write;
use std::path::Path;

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
            path: shown(path),
            source,
        }
    }
}

/// A path for a one-line message: as is, or quoted and escaped when it holds a newline
/// or another control character (which would split or garble the line).
pub fn shown(path: &Path) -> String {
    let s = path.display().to_string();
    if s.chars().any(char::is_control) {
        format!("{s:?}")
    } else {
        s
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
    let mut tmp = temp_file_in(dir).map_err(err)?;
    tmp.write_all(bytes).map_err(err)?;
    tmp.as_file().sync_all().map_err(err)?;
    public(tmp.as_file()).map_err(err)?;
    tmp.persist(path).map_err(|e| err(e.error))?;
    Ok(())
}

/// This machine's name, as it goes into temporary file names ("" if unknown).
fn host() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname NUL-terminates within it
    // (the last byte stays 0 whatever it writes).
    let r = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len() - 1) };
    if r != 0 {
        return String::new();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(0);
    String::from_utf8_lossy(&buf[..end])
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '.')
        .collect()
}

/// `.nutcracker-<host>-`: the start of every temporary file name of this program on
/// this machine; the pid and a random part follow.
fn temp_prefix_host() -> String {
    format!(".nutcracker-{}-", host())
}

/// A temporary file in `dir` named `.nutcracker-<host>-<pid>-XXXXXX.tmp`, so that a later
/// run can tell a leftover of a killed process (SIGKILL runs no destructor) from the
/// file of a run still going, see [`remove_stale_temps`].
pub fn temp_file_in(dir: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    tempfile::Builder::new()
        .prefix(&format!("{}{}-", temp_prefix_host(), std::process::id()))
        .suffix(".tmp")
        .tempfile_in(dir)
}

fn pid_alive(pid: i32) -> bool {
    // SAFETY: signal 0 only checks for existence; EPERM means it exists (another user).
    pid > 0
        && (unsafe { libc::kill(pid, 0) } == 0
            || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM))
}

/// Remove the temporary files in `dir` left by processes of this machine that are gone;
/// returns how many. Files of live processes and of other hosts (a shared file system
/// under a cluster, where the pid means nothing here) are left alone.
pub fn remove_stale_temps(dir: &Path) -> usize {
    let prefix = temp_prefix_host();
    let Ok(rd) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in rd.flatten() {
        let name = e.file_name();
        let Some(rest) = name
            .to_str()
            .filter(|n| n.ends_with(".tmp"))
            .and_then(|n| n.strip_prefix(&prefix))
        else {
            continue;
        };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<i32>().ok()) else {
            continue;
        };
        if !pid_alive(pid) && std::fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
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

/// Deserialize an `f64` that JSON wrote as `null` (serde_json writes NaN so) back to NaN:
/// `#[serde(deserialize_with = "crate::base::io::nan_if_null")]`.
pub fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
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
    use super::*;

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
    fn stale_temporaries_of_dead_processes_are_removed() {
        let d = tempfile::tempdir().unwrap();
        let mut dead = std::process::Command::new("true").spawn().unwrap();
        let dead_pid = dead.id();
        dead.wait().unwrap();
        let stale = d
            .path()
            .join(format!("{}{dead_pid}-abc123.tmp", temp_prefix_host()));
        let live = temp_file_in(d.path()).unwrap();
        let other_host = d
            .path()
            .join(format!(".nutcracker-elsewhere-{dead_pid}-x.tmp"));
        let result = d.path().join("profiles.csv");
        for p in [&stale, &other_host, &result] {
            std::fs::write(p, b"x").unwrap();
        }
        assert_eq!(remove_stale_temps(d.path()), 1);
        assert!(!stale.exists());
        assert!(live.path().exists() && other_host.exists() && result.exists());
    }
}
