//! With the `torch` feature, puts libtorch's folder on the rpath of the package's binaries, tests
//! and benches, so that they start without `LD_LIBRARY_PATH` (tch does not do it: its known
//! issue). `DEP_TCH_LIBTORCH_LIB` comes from the `torch-sys` build script (`links = "tch"`).
//! The build script of the two packages that link libtorch: `drape` and `drape-perception-tch`
//! (its `build = "../../build.rs"`).

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if std::env::var_os("CARGO_FEATURE_TORCH").is_none() {
        return;
    }
    if let Some(lib) = std::env::var_os("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.to_string_lossy());
    }
}
