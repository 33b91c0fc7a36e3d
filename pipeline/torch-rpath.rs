//! Gives this package's binaries and tests an rpath to libtorch, so that they run
//! without LD_LIBRARY_PATH. torch-sys (a direct dependency for this reason alone)
//! publishes the lib directory it linked against as DEP_TCH_LIBTORCH_LIB.
fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(lib_dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib_dir}");
    }
}
