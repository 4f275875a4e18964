//! Engines run in a session of their own, and everything in it is ended.
//!
//! Killing only the direct child is not enough: `mpirun` killed by SIGKILL leaves its
//! ranks running with PPID 1, and an engine (or a wrapper script) may fork helpers. A
//! process group is not enough either: Open MPI puts every rank in a process group of
//! its own (seen here with Open MPI 4.1: `mpirun -np 2` gave three groups). The ranks do
//! stay in mpirun's session, and a session id survives orphaning, so the runner starts
//! the engine with `setsid()` (it leads a new session and a new process group, both with
//! its pid as id) and [`Group::end`]s every process of that session: SIGTERM, then
//! SIGKILL to whatever is left after a grace period. Members are read from /proc.
//!
//! A terminal's Ctrl-C no longer reaches the engine directly (it has no controlling
//! terminal); the runner forwards it by ending the session.
//!
//! While an engine runs, its id and its members' pids (refreshed by [`Group::refresh`]
//! about once a second by the runner) are listed in fixed arrays here, so that the "second
//! signal exits at once" path of [`crate::interrupt`] can SIGKILL them before the
//! process exits instead of orphaning them.

use std::process::Child;
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

/// Time the members get between SIGTERM and SIGKILL: `mpirun` needs a moment to forward
/// the SIGTERM to its ranks and collect them.
pub const GRACE: Duration = Duration::from_secs(3);

const SLOTS: usize = 64;
const PIDS: usize = 64;

/// Session ids of running engines (0 = free slot), and their last known members.
/// Fixed-size so that a signal handler can read them without allocating or locking.
static LIVE: [AtomicI32; SLOTS] = [const { AtomicI32::new(0) }; SLOTS];
static MEMBERS: [[AtomicI32; PIDS]; SLOTS] = [const { [const { AtomicI32::new(0) }; PIDS] }; SLOTS];

fn register(id: i32) -> Option<usize> {
    // More than 64 engines at once is not a case this tool runs; such an engine is still
    // ended by its runner, only not by the second-signal path.
    LIVE.iter().position(|slot| {
        slot.compare_exchange(0, id, Ordering::SeqCst, Ordering::SeqCst)
            .is_ok()
    })
}

/// SIGKILL every registered engine: its process group and its last known members.
/// Only async-signal-safe calls: atomics and kill(2).
pub fn kill_all_now() {
    for (slot, pids) in LIVE.iter().zip(&MEMBERS) {
        let g = slot.load(Ordering::SeqCst);
        if g > 0 {
            // SAFETY: kill(2) has no memory effects; a stale id names a process that is
            // gone (a pid reused within one 50 ms poll is the accepted risk).
            unsafe {
                libc::kill(-g, libc::SIGKILL);
                for p in pids {
                    let p = p.load(Ordering::SeqCst);
                    if p > 0 {
                        libc::kill(p, libc::SIGKILL);
                    }
                }
            }
        }
    }
}

/// Pids of the live (not zombie) processes of session `sid`, read from /proc. Where
/// /proc is unavailable, kill(-sid, 0) tells whether the leader's process group (zombies
/// included) still exists, and the answer is `[sid]` or empty.
pub fn members(sid: i32) -> Vec<i32> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir("/proc") else {
        // SAFETY: signal 0 only checks for existence.
        let alive = unsafe { libc::kill(-sid, 0) } == 0;
        return if alive { vec![sid] } else { Vec::new() };
    };
    for e in rd.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<i32>().ok()) else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else {
            continue;
        };
        // `pid (comm) state ppid pgrp session …`; comm may hold spaces and parentheses.
        let Some(rest) = stat.rfind(')').map(|i| &stat[i + 1..]) else {
            continue;
        };
        let f: Vec<&str> = rest.split_whitespace().collect();
        if f.len() > 3 && f[0] != "Z" && f[0] != "X" && f[3].parse() == Ok(sid) {
            out.push(pid);
        }
    }
    out
}

/// Make a command's child lead a new session (and process group); see the module text.
pub fn own_session(cmd: &mut std::process::Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: setsid(2) is async-signal-safe, as pre_exec requires; it cannot fail in
    // a freshly forked child, which leads no group yet.
    unsafe {
        cmd.pre_exec(|| {
            if libc::setsid() < 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// A started engine: its session is ended when this is dropped, whatever the way out
/// of the runner (timeout, signal, error, or a normal exit that left helpers behind).
pub struct Group {
    child: Child,
    id: i32,
    slot: Option<usize>,
    ended: bool,
}

impl Group {
    /// Take over a child started with [`own_session`].
    pub fn new(child: Child) -> Group {
        let id = child.id() as i32;
        let slot = register(id);
        Group {
            child,
            id,
            slot,
            ended: false,
        }
    }

    pub fn child(&mut self) -> &mut Child {
        &mut self.child
    }

    /// Record the current members for the second-signal path.
    pub fn refresh(&self) {
        if let Some(s) = self.slot {
            let m = members(self.id);
            for (k, p) in MEMBERS[s].iter().enumerate() {
                p.store(m.get(k).copied().unwrap_or(0), Ordering::SeqCst);
            }
        }
    }

    fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on our child's group and on the members of its session.
        unsafe {
            libc::kill(-self.id, sig);
            for p in members(self.id) {
                libc::kill(p, sig);
            }
        }
    }

    /// End the session: SIGTERM to all members, up to `grace` for them to go, SIGKILL
    /// to the rest; reap the leader. Returns how long it took.
    pub fn end(&mut self, grace: Duration) -> Duration {
        let t0 = Instant::now();
        if self.ended {
            return Duration::ZERO;
        }
        self.ended = true;
        // Reap a leader that has already exited first, so that its pid (the session id)
        // is certainly not reused while we signal.
        let _ = self.child.try_wait();
        self.signal(libc::SIGTERM);
        let mut killed = false;
        loop {
            // Reaped, the leader no longer counts; orphans are reaped by init.
            let _ = self.child.try_wait();
            if members(self.id).is_empty() {
                break;
            }
            let waited = t0.elapsed();
            if !killed && waited > grace {
                self.signal(libc::SIGKILL);
                killed = true;
            } else if killed && waited > grace + Duration::from_secs(5) {
                // A member in uninterruptible sleep: nothing more can be done here.
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.wait();
        if let Some(s) = self.slot {
            for p in &MEMBERS[s] {
                p.store(0, Ordering::SeqCst);
            }
            LIVE[s].store(0, Ordering::SeqCst);
        }
        t0.elapsed()
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        self.end(GRACE);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ending_a_session_ends_its_orphans_and_other_groups() {
        let dir = tempfile::tempdir().unwrap();
        let pidfile = dir.path().join("grandchild");
        // The shell forks a grandchild in a process group of its own (as mpirun does
        // with its ranks); both ignore TERM, so SIGKILL after the grace must take both.
        let script = format!(
            "trap '' TERM; set -m; (trap '' TERM; sleep 300) & echo $! > {}; sleep 300",
            pidfile.display()
        );
        let mut cmd = std::process::Command::new("sh");
        cmd.args(["-c", &script]);
        own_session(&mut cmd);
        let mut g = Group::new(cmd.spawn().unwrap());
        let t0 = Instant::now();
        while !pidfile.exists() && t0.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(10));
        }
        std::thread::sleep(Duration::from_millis(100));
        let id = g.id;
        assert!(members(id).len() >= 2, "{:?}", members(id));
        let took = g.end(Duration::from_millis(300));
        assert!(members(id).is_empty(), "survivors {:?}", members(id));
        assert!(took < Duration::from_secs(3), "{took:?}");
        assert!(LIVE.iter().all(|s| s.load(Ordering::SeqCst) != id));
    }
}
