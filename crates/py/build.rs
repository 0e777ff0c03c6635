// The extension's SONAME is `libpardiso.so`: Ipopt's run-time loader then finds
// the already imported `_core` for `linear_solver pardiso` (src/pardiso.rs).
fn main() {
    let target_os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    if target_os == "linux" {
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libpardiso.so");
    }
}
