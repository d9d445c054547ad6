//! Rebuilds the daemon when the embedded browser app in `web/` changes.

fn main() {
    println!("cargo:rerun-if-changed=../web");
}
