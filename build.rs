//! Build facts for `nutcracker --version`: the git commit and the CPU the code was
//! compiled for. Neither may fail the build: a tarball without `.git`, or no `git`, gives
//! "unknown".

use std::process::Command;

fn run(cmd: &str, args: &[&str]) -> Option<String> {
    let o = Command::new(cmd).args(args).output().ok()?;
    let s = String::from_utf8(o.stdout).ok()?.trim().to_string();
    (o.status.success() && !s.is_empty()).then_some(s)
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let commit = run("git", &["rev-parse", "--short", "HEAD"]).unwrap_or_else(|| "unknown".into());
    if commit != "unknown" {
        // A new commit or checkout changes HEAD or the branch it points to (not the
        // other branches: worktrees share them, and their commits must not rebuild this).
        for p in ["HEAD", "packed-refs"] {
            if let Some(path) = run("git", &["rev-parse", "--git-path", p]) {
                println!("cargo:rerun-if-changed={path}");
            }
        }
        if let Some(r) = run("git", &["symbolic-ref", "-q", "HEAD"]) {
            if let Some(path) = run("git", &["rev-parse", "--git-path", &r]) {
                println!("cargo:rerun-if-changed={path}");
            }
        }
    }
    println!("cargo:rustc-env=NUTCRACKER_GIT_COMMIT={commit}");

    // RUSTFLAGS as cargo passes them (.cargo/config.toml's target-cpu=native included).
    let flags = std::env::var("CARGO_ENCODED_RUSTFLAGS").unwrap_or_default();
    let args: Vec<&str> = flags.split('\x1f').collect();
    let mut cpu = None;
    for (i, a) in args.iter().enumerate() {
        let opt = match a.strip_prefix("-C") {
            Some("") => args.get(i + 1).copied().unwrap_or(""),
            Some(rest) => rest,
            None => continue,
        };
        if let Some(c) = opt.strip_prefix("target-cpu=") {
            cpu = Some(c.to_string());
        }
    }
    let cpu = match cpu.as_deref() {
        // `native` means this machine's CPU: name it, as the binary may not run elsewhere.
        Some("native") => {
            let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
            let host = run(&rustc, &["--print", "target-cpus"]).and_then(|t| {
                t.lines()
                    .find(|l| l.trim_start().starts_with("native"))
                    .and_then(|l| l.split("currently ").nth(1))
                    .map(|s| s.trim_end_matches(|c| c == ')' || c == '.').to_string())
            });
            match host {
                Some(h) => format!("native ({h})"),
                None => "native".into(),
            }
        }
        Some(c) => c.to_string(),
        None => "generic".into(),
    };
    let target = std::env::var("TARGET").unwrap_or_else(|_| "unknown".into());
    println!("cargo:rustc-env=NUTCRACKER_TARGET_CPU={cpu}");
    println!("cargo:rustc-env=NUTCRACKER_TARGET={target}");
    println!("cargo:rerun-if-env-changed=CARGO_ENCODED_RUSTFLAGS");
}
