//! Points the linker and the run-time loader at the MuJoCo that scripts/setup.sh
//! fetched, so that no one has to export LD_LIBRARY_PATH.
use std::path::PathBuf;

fn main() {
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
