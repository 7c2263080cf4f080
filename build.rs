//! Points the linker and the run-time loader at the MuJoCo that scripts/setup.sh
//! fetched, so that no one has to export LD_LIBRARY_PATH; and stamps the
//! binary with the git commit it was built from (`LAGVAE_GIT_COMMIT`), which
//! the sweep's trial records carry.
use std::path::PathBuf;

/// `git` in the crate's folder, its trimmed stdout if it succeeds.
fn git(args: &[&str]) -> Option<String> {
    let out = std::process::Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    // Rebuilt when HEAD moves: a checkout changes HEAD, a commit its ref.
    for f in ["HEAD", "packed-refs"] {
        if let Some(p) = git(&["rev-parse", "--git-path", f]) {
            println!("cargo:rerun-if-changed={p}");
        }
    }
    if let Some(r) = git(&["symbolic-ref", "-q", "HEAD"]) {
        if let Some(p) = git(&["rev-parse", "--git-path", &r]) {
            println!("cargo:rerun-if-changed={p}");
        }
    }
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=LAGVAE_GIT_COMMIT={commit}");
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    println!("cargo:rerun-if-changed=third_party/mujoco/lib");
    let dir = std::env::var("MUJOCO_DYNAMIC_LINK_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from("third_party/mujoco/lib"));
    if !dir.join("libmujoco.so").exists() {
        // One line, as cargo prints it: the fix is always the same.
        eprintln!(
            "error: MuJoCo 3.17.0 not found in {} - run scripts/setup.sh first",
            dir.display()
        );
        println!(
            "cargo:warning=MuJoCo 3.17.0 not found in {} - run scripts/setup.sh first",
            dir.display()
        );
        std::process::exit(1);
    }
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", dir.display());
}
