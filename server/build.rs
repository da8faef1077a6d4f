//! Names the commit the binary is built from, for `slamboard_build_info` and `--version`:
//! `SLAMBOARD_COMMIT` when the build sets it (a container build, which has no `.git`), else
//! the checkout's `HEAD` as git reports it, else `unknown`.

use std::path::Path;
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-env-changed=SLAMBOARD_COMMIT");
    let git = Path::new("../.git");
    // A new commit moves the branch's ref (or packed-refs); a checkout moves HEAD.
    for f in ["HEAD", "packed-refs"] {
        if git.join(f).exists() {
            println!("cargo:rerun-if-changed=../.git/{f}");
        }
    }
    if let Ok(head) = std::fs::read_to_string(git.join("HEAD"))
        && let Some(r) = head.trim().strip_prefix("ref: ")
        && git.join(r).exists()
    {
        println!("cargo:rerun-if-changed=../.git/{r}");
    }
    let commit = std::env::var("SLAMBOARD_COMMIT")
        .ok()
        .filter(|c| !c.trim().is_empty())
        .or_else(|| {
            Command::new("git")
                .args(["rev-parse", "--short=12", "HEAD"])
                .output()
                .ok()
                .filter(|o| o.status.success())
                .and_then(|o| String::from_utf8(o.stdout).ok())
        })
        .map_or_else(|| "unknown".to_owned(), |c| c.trim().to_owned());
    println!("cargo:rustc-env=SLAMBOARD_COMMIT={commit}");
}
